"""ulmlpv.io: the run-metrics tables."""

import math

import numpy as np
import pandas as pd

from ulmlpv.io import write_rows


def test_write_rows_matches_the_pandas_csv_and_keeps_full_precision_in_parquet(tmp_path):
    rows = [
        {"controller": "lpv_ulm", "diverged": False, "diverged_at": None, "mae": 0.0310123456789, "switches": 3},
        {"controller": "ip, fast", "diverged": np.bool_(True), "diverged_at": 12.5, "mae": math.nan,
         "switches": np.int64(12)},
        {"controller": "lpv_only", "diverged": False, "mae": 1.23456789e-7, "switches": 0},  # no diverged_at key
    ]
    cols = ("controller", "diverged", "diverged_at", "mae", "switches")
    write_rows(tmp_path / "runs.csv", rows, cols, parquet=True)
    want = pd.DataFrame([{c: r.get(c) for c in cols} for r in rows]).to_csv(index=False, float_format="%.6g")
    assert (tmp_path / "runs.csv").read_text() == want
    back = pd.read_parquet(tmp_path / "runs.parquet")
    assert list(back.columns) == list(cols)
    assert back["mae"][0] == 0.0310123456789 and math.isnan(back["mae"][1])
    assert back["switches"].tolist() == [3, 12, 0] and back["controller"][1] == "ip, fast"
