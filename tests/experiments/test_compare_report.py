import numpy as np

from ulmlpv.experiments.summary import summarise
from ulmlpv.report.compare import rich_table, table_text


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
    assert res["reduction_vs_ip"]["valid"] is False and res["reduction"]["valid"] is True
    assert res["metrics"]["ip"]["oscillating_runs"] == 1 and len(res["runs"]) == 32
    t = rich_table(res)
    assert t["columns"] == ["metric", "lpv_ulm", "lpv_only", "lpv_ff", "ip"] and len(t["rows"]) == 6
    assert "vs lpv_only  MAE +90.0 %" in table_text(res)
    assert "not a result (ip oscillated in 1 of 8 runs)" in table_text(res)


def test_an_oscillating_side_makes_a_reduction_invalid_and_the_gate_names_it():
    from ulmlpv.experiments.summary import invalid_reductions

    runs = _runs()
    res = summarise(runs, ["lpv_ulm", "lpv_only", "lpv_ff", "ip"], 200, 0.95, seed=3)
    assert invalid_reductions(res, ["lpv_ulm", "lpv_only", "lpv_ff", "ip"]) == {
        "ip": "ip oscillated in 1 of 8 runs"}
    for r in runs:  # LPV+ULM oscillating once invalidates every reduction
        r["oscillating"] = r["controller"] == "lpv_ulm" and r["profile"] == "random-3"
    res = summarise(runs, ["lpv_ulm", "lpv_only", "lpv_ff", "ip"], 200, 0.95, seed=3)
    bad = invalid_reductions(res, ["lpv_ulm", "lpv_only", "lpv_ff", "ip"])
    assert set(bad) == {"lpv_only", "lpv_ff", "ip"} and all("lpv_ulm oscillated in 1 of 8" in v for v in bad.values())


def _with_cycles(n_rep):
    rng = np.random.default_rng(1)
    out = _runs()
    for _ in range(n_rep):
        for name, f, pa in (("lpv_ulm", 0.5, 100.0), ("lpv_only", 1.0, 50.0), ("lpv_ff", 0.6, 50.0),
                            ("ip", 0.55, 90.0)):
            e = f * rng.uniform(0.009, 0.011)
            out.append({"controller": name, "profile": "udds", "diverged": False, "oscillating": False, "mae": e,
                        "rms": e, "max": 3 * e, "outside_band": 0.0, "pedal_activity": pa, "switches": 4})
    return out


def test_every_baseline_under_its_own_key_with_effort_and_cycles_apart():
    names = ["lpv_ulm", "lpv_only", "lpv_ff", "ip"]
    res = summarise(_with_cycles(5), names, 500, 0.95, seed=3)
    assert res["n_runs"] == 8 and res["reduction_vs_lpv_only"] == res["reduction"]  # headline: random profiles
    assert res["reduction_vs_lpv_ff"] == res["reduction_vs_feedforward"]
    assert res["reduction_vs_lpv_only"]["pedal_activity_ratio"] == 1.0 and res["reduction"]["mae_n"] == 8
    cyc = res["cycles"]["udds"]
    assert cyc["n_runs"] == 5 and cyc["metrics"]["lpv_ulm"]["pedal_activity"] == 100.0
    assert cyc["reduction_vs_lpv_only"]["pedal_activity_ratio"] == 2.0  # twice the effort, visible
    assert cyc["reduction_vs_lpv_only"]["mae_ci_low"] is not None
    assert "udds (5 runs)" in table_text(res) and "pedal x2.00" not in table_text(res).split("udds")[0]


def test_cycles_with_fewer_than_five_runs_have_no_interval():
    res = summarise(_with_cycles(2), ["lpv_ulm", "lpv_only", "lpv_ff", "ip"], 500, 0.95, seed=3)
    r = res["cycles"]["udds"]["reduction_vs_lpv_only"]
    assert r["mae"] is not None and r["mae_ci_low"] is None
    assert "n/a (2 runs)" in table_text(res)
