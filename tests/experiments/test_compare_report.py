import numpy as np

from ulmlpv.experiments.compare import rich_table, summarise, table_text


def _runs():
    rng = np.random.default_rng(0)
    out = []
    for i in range(8):
        base = rng.uniform(0.2, 0.4)
        for name, f in (("lpv_ulm", 0.1), ("lpv_only", 1.0), ("lpv_ff", 0.2), ("ip", 0.15)):
            out.append({"controller": name, "profile": f"random-{i}", "diverged": False,
                        "oscillating": name == "ip" and i == 0, "mae": f * base, "rms": 1.2 * f * base,
                        "max": 3 * f * base, "outside_band": 0.0, "pedal_activity": 50.0, "switches": 10})
    return out


def test_summary_reductions_and_tables():
    res = summarise(_runs(), ["lpv_ulm", "lpv_only", "lpv_ff", "ip"], 500, 0.95, seed=3)
    assert abs(res["reduction"]["mae"] - 90.0) < 1e-9 and abs(res["reduction_vs_feedforward"]["mae"] - 50.0) < 1e-9
    assert res["reduction"]["outside_band"] is None  # the baseline never left the band: no reduction
    assert res["reduction_vs_ip"]["note"] == "ip oscillated in 1 of 8 runs"
    assert res["metrics"]["ip"]["oscillating_runs"] == 1 and len(res["runs"]) == 32
    t = rich_table(res)
    assert t["columns"] == ["metric", "lpv_ulm", "lpv_only", "lpv_ff", "ip"] and len(t["rows"]) == 6
    assert "vs lpv_only  MAE +90.0 %" in table_text(res)
