"""The shift and launch zoom figures are drawn from the logged columns."""

import numpy as np

from ulmlpv.report.figures import event_figures


def _series(v0):
    t = np.arange(0.0, 12.0, 0.01)
    gear = np.where(t < 6.0, 1.0, 2.0)
    d = {"t": t, "v_ref": v0 + t, "v": v0 + t, "u": 30 + 0 * t, "u_cmd": 30 + 0 * t, "gear": gear,
         "shift": ((t >= 6.0) & (t < 6.3)).astype(float), "u_lpv": 0 * t, "u_ulm": 30 + 0 * t,
         "delta_hat": 0 * t, "ulm_hold": ((t >= 6.0) & (t < 6.6)).astype(float)}
    return {"lpv_ulm": d, "lpv_ff": {k: d[k] for k in ("t", "v_ref", "v", "u", "gear")}}


def test_shift_and_launch_figures(tmp_path):
    paths = event_figures(tmp_path, _series(0.0), "t")
    assert sorted(p.name for p in paths) == ["launch.png", "shift.png"]
    assert all(p.stat().st_size > 10000 for p in paths)
    (tmp_path / "b").mkdir()
    assert [p.name for p in event_figures(tmp_path / "b", _series(10.0), "t")] == ["shift.png"]  # no launch
