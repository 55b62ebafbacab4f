"""The controller boundary: the run-time controller takes h and alpha from its design."""

import numpy as np
import pytest

from ulmlpv.boundary import Controller
from ulmlpv.design.lpv import DesignResult
from ulmlpv.design.runtime import alpha_range, ip_design, runtime_controller
from ulmlpv.design.scheduled import H_ALPHA_RATIO, H_AP, H_H, H_OFF, H_USE_ULM, O_RHO_EXTRA, GainTables, UlmRuntime
from ulmlpv.errors import ConfigError
from ulmlpv.ulm.law import alpha_pct

TABLES = GainTables(np.array([0.0, 100.0]), np.array([0.0, 50.0]), np.full((2, 2), 40.0), np.array([0.0, 100.0]),
                    np.full(2, 40.0))


def _design(alpha=5.0, alpha_range=None, h=0.01):
    rows, names = [[10.0, 80.0], [0.0, 40.0]], ["b", "P_d"]
    if alpha_range is not None:
        rows.append([1.0 / alpha_range[1], 1.0 / alpha_range[0]])
        names.append("inv_alpha")
        alpha = float("nan")
    nv, nx = 2 ** len(rows), 2
    rng = np.random.default_rng(0)
    return DesignResult(name="lpv_ulm", AK=-np.eye(nx) + 0.1 * rng.standard_normal((nv, nx, nx)),
                        BK=rng.standard_normal((nv, nx, 1)), CK=rng.standard_normal((nv, 1, nx)),
                        DK=np.zeros((nv, 1, 1)), rho_vertices=np.zeros((nv, len(rows))), rho_names=names,
                        bounds=np.array(rows), gamma=1.0, alpha=alpha, h=h, tau_in=0.1)


def test_fixed_alpha_is_the_designs():
    d = _design(alpha=5.0, h=0.005)
    c = runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9))
    assert c.params[H_AP] == alpha_pct(d.alpha) and c.params[H_H] == c.h == d.h
    assert runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9), alpha=5.0).params.tolist() == c.params.tolist()
    with pytest.raises(ConfigError, match="differs from the design's alpha"):
        runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9), alpha=6.0)
    with pytest.raises(ConfigError, match="follows the pedal gain"):
        runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9, alpha_gain_ratio=2.0, mass=1500.0))


def test_scheduled_alpha_must_lie_in_the_designs_range():
    d = _design(alpha_range=(3.0, 12.0))
    assert alpha_range(d) == pytest.approx((3.0, 12.0))
    for a in (3.0, 7.0, 12.0):
        c = runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9), alpha=a)
        assert c.params[H_AP] == alpha_pct(a)
        assert c.params[int(c.params[H_OFF + O_RHO_EXTRA])] == 1.0 / a  # the frozen third parameter
    for a in (2.9, 12.5):
        with pytest.raises(ConfigError, match="outside the design's scheduled range"):
            runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9), alpha=a)
    with pytest.raises(ConfigError, match="give the run-time alpha"):
        runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9))


def test_gain_following_design_needs_the_ratio():
    d = _design(alpha=float("nan"))
    with pytest.raises(ConfigError, match="alpha_gain_ratio"):
        runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9))
    c = runtime_controller(d, TABLES, ulm=UlmRuntime(phi=0.9, alpha_gain_ratio=2.0, mass=1500.0))
    assert c.params[H_ALPHA_RATIO] == 2.0


def test_lpv_only_ignores_alpha_and_ip_is_a_fixed_alpha_design():
    c = runtime_controller(_design(), TABLES, name="lpv_only", alpha=99.0)
    assert c.name == "lpv_only" and c.params[H_USE_ULM] == 0.0
    ip = ip_design(kp=2.0, ki=0.5, alpha=5.0, h=0.01)
    c = runtime_controller(ip, TABLES, ulm=UlmRuntime(form="disturbance", phi=0.9), alpha=5.0)
    assert c.name == "ip" and c.params[H_AP] == alpha_pct(5.0)


def test_the_runtime_controller_is_a_boundary_controller():
    c = runtime_controller(_design(), TABLES, ulm=UlmRuntime(phi=0.9))
    assert isinstance(c, Controller) and c.out_names and c.initial_state(10.0).ndim == 1
