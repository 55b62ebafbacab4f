"""The ULM's pedal model (ulmlpv.ulm.pedal): per-side lags, and the scenario option around it."""

import math

import numpy as np
import pytest

from ulmlpv.ulm.pedal import continuous_tau, identified_lags, pedal_gain, split_step

H = 0.01


def test_split_step_is_two_lags_one_per_side():
    """A throttle step goes through the throttle lag only, a brake step through the brake lag only."""
    c_t, c_b = pedal_gain(H, 0.2), pedal_gain(H, 0.1)
    p_t = p_b = 0.0
    for _ in range(20):  # 0.2 s of +10 %
        p_t, p_b = split_step(p_t, p_b, 10.0, c_t, c_b)
    assert p_b == 0.0
    assert p_t == pytest.approx(10.0 * (1 - math.exp(-0.2 / 0.2)), rel=1e-12)
    for _ in range(10):  # 0.1 s of -10 %: the throttle lag decays, the brake lag builds up
        p_t, p_b = split_step(p_t, p_b, -10.0, c_t, c_b)
    assert p_t == pytest.approx(10.0 * (1 - math.exp(-1.0)) * math.exp(-0.1 / 0.2), rel=1e-12)
    assert p_b == pytest.approx(-10.0 * (1 - math.exp(-0.1 / 0.1)), rel=1e-12)


def test_continuous_tau_keeps_the_discrete_mean_delay():
    """h / c: the mean delay of p[k] = p[k-1] + c (u[k-1] - p[k-1]), about T + h/2."""
    c = pedal_gain(H, 0.21)
    k = np.arange(1, 20000)
    impulse = c * (1 - c) ** (k - 1)  # response at sample k to a unit pulse at sample 0
    assert continuous_tau(H, 0.21) == pytest.approx(H * float(np.sum(k * impulse)), rel=1e-9)
    assert continuous_tau(H, 0.21) == pytest.approx(0.21 + H / 2, abs=1e-4)
    with pytest.raises(ValueError):
        pedal_gain(H, 0.0)


def test_identified_lags_from_the_step_tests_or_the_one_T():
    assert identified_lags({"T_throttle": 0.211, "T_brake": 0.117}, 0.164) == (0.211, 0.117)
    assert identified_lags({}, 0.164) == (0.164, 0.164)  # a model from a file without the two lags
    assert identified_lags({"T_throttle": float("nan"), "T_brake": 0.1}, 0.2) == (0.2, 0.2)


def test_pedal_model_option_moves_only_the_ulm_keys():
    """pedal_model: none (the default) is left out of the ulm section, so no existing cache key moves;
    identified is a synthesis input of the LPV+ULM design, not of LPV-only."""
    from ulmlpv.config.loader import load_scenario
    from ulmlpv.experiments.stages import synth_config

    base = load_scenario("scenarios/paper.yaml", [])
    none = load_scenario("scenarios/paper.yaml", ["ulm.pedal_model=none"])
    ident = load_scenario("scenarios/paper.yaml", ["ulm.pedal_model=identified"])
    assert "pedal_model" not in synth_config(base, "lpv_ulm")["ulm"]
    assert synth_config(none, "lpv_ulm") == synth_config(base, "lpv_ulm")
    assert synth_config(ident, "lpv_ulm")["ulm"]["pedal_model"] == "identified"
    assert synth_config(ident, "lpv_only") == synth_config(base, "lpv_only")


def test_scenario_pedal_model_reaches_design_and_kernel_but_not_the_ipi():
    """identified: the synthesis model gets the nominal T, the LPV+ULM kernel the per-side lags, and
    the model-free iPI none of it."""
    from types import SimpleNamespace

    from ulmlpv.config.loader import load_scenario
    from ulmlpv.design import scheduled as S
    from ulmlpv.design import vehicle as vehicle_design
    from ulmlpv.design.scheduled import UlmRuntime

    nm = SimpleNamespace(T=0.164, meta={"T_throttle": 0.211, "T_brake": 0.117})
    sc = load_scenario("scenarios/paper.yaml", ["ulm.pedal_model=identified"]).scenario
    assert vehicle_design.pedal_lags(sc, nm) == (0.211, 0.117)
    assert vehicle_design.pedal_lags(load_scenario("scenarios/paper.yaml", []).scenario, nm) is None
    tables = S.GainTables(np.array([0.0, 100.0]), np.array([0.0, 50.0]), np.full((2, 2), 30.0),
                          np.array([0.0, 100.0]), np.full(2, 80.0))
    ip = vehicle_design.ip_controller(sc, tables, UlmRuntime(pedal_taus=(0.211, 0.117)))
    assert ip.params[S.H_PEDAL_CT] == 0.0 and ip.params[S.H_PEDAL_CB] == 0.0
    K = S.VertexControllers(np.zeros((4, 1, 1)), np.zeros((4, 1, 1)), np.zeros((4, 1, 1)), np.zeros((4, 1, 1)),
                            [[10.0, 90.0], [0.0, 50.0]])
    p = S.pack_params(K, tables, h=H, ulm=UlmRuntime(pedal_taus=(0.211, 0.117)))
    assert p[S.H_PEDAL_CT] == pytest.approx(pedal_gain(H, 0.211))
    assert p[S.H_PEDAL_CB] == pytest.approx(pedal_gain(H, 0.117))
