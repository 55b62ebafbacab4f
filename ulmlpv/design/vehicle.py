"""The composition of a vehicle design from a scenario: the gain box, the design
specifications (model, weights, ULM setup, pole region), the synthesis options, and the
run-time controllers of the comparison (gain tables, the ULM's run-time settings, the nominal
feedforward).

Pure functions of (scenario, nominal model, designs); the stages (:mod:`ulmlpv.experiments.stages`)
call them and take care of caching. Every scenario-level inconsistency that the schema
cannot see alone (a filter faster than the sample time, alpha outside its scheduled
range, ...) is a :class:`~ulmlpv.errors.ConfigError` naming the keys.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ulmlpv.design.generalised import UlmSetup, Weights
from ulmlpv.design.grid_design import GridSettings
from ulmlpv.design.lpv import DesignResult, DesignSpec
from ulmlpv.design.runtime import ip_design, runtime_controller
from ulmlpv.design.scheduled import GainTables, KernelController, UlmRuntime
from ulmlpv.errors import ConfigError
from ulmlpv.synthesis.core import SynthesisOptions
from ulmlpv.ulm.extended import DesignModel
from ulmlpv.ulm.filters import UlmFilter, lag_pole
from ulmlpv.ulm.pedal import identified_lags

if TYPE_CHECKING:
    from ulmlpv.config.schema import Scenario, UlmConfig
    from ulmlpv.vehicle.nominal import NominalModel

__all__ = ["CONTROLLERS", "DESIGN_OF", "gain_box", "design_specs", "synthesis_options", "acceleration_mode",
           "ulm_filter", "pedal_lags", "gain_tables", "runtime_controllers", "ip_controller"]

CONTROLLERS = ("lpv_ulm", "lpv_only", "lpv_ff", "lpv_2dof", "ip", "lpv_only_untuned")
#: The synthesis (design structure) each controller runs on.
DESIGN_OF = {"lpv_ulm": "lpv_ulm", "lpv_only": "lpv_only", "lpv_ff": "lpv_only", "lpv_2dof": "lpv_2dof",
             "lpv_only_untuned": "lpv_only"}


#: The gain box's lower edge is at least this fraction of its upper edge.
MIN_GAIN_FRACTION = 0.05


def gain_box(sc: Scenario, nm: NominalModel) -> tuple[float, float]:
    """The box of b (N per % pedal): throttle and brake gains over the design speed range.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    nm : NominalModel
        The identified nominal model.
    """
    lo_v, hi_v = sc.design.speed_range
    r = nm.gain_ranges(lo_v, hi_v, sc.nominal.gain_kind, u_min=sc.nominal.gain_floor_pct)
    lo = min(r["A_t"][0], r["A_b"][0])
    hi = max(r["A_t"][1], r["A_b"][1])
    # a slope characteristic can be flat (gain ~ 0): the plant would lose its input there
    lo = max(lo, MIN_GAIN_FRACTION * hi)
    return float(lo), float(hi)


def design_specs(sc: Scenario, nm: NominalModel) -> dict[str, DesignSpec]:
    """DesignSpec of the LPV+ULM, LPV-only and 2-DOF LPV designs (same weights and box; the
    2-DOF design measures a_ref - a_m as well).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    nm : NominalModel
        The identified nominal model.
    """
    h = sc.simulation.controller_dt
    k_drag = 0.5 * nm.rho_air * nm.c_d * nm.area
    model = DesignModel(nm.mass, k_drag, nm.T)
    weights = Weights.from_config(sc.design.weights)
    u = sc.ulm
    ulm = UlmSetup(u.alpha, u.form, u.filter.kind, u.filter.tau, h, u.alpha_gain_ratio, u.filter.T,
                   acceleration_mode(u), pedal_tau=nm.T if u.pedal_model == "identified" else None)
    pr = sc.synthesis.pole_region
    common = dict(
        model=model, weights=weights, tau_in=sc.design.input_filter_tau, b_range=gain_box(sc, nm),
        speed_range=tuple(sc.design.speed_range), h=h,
        r_max=pr.max_modulus, alpha_min=pr.min_decay or None, zeta_min=pr.min_damping or None,
        grid_points=sc.synthesis.grid_points,
        grid=GridSettings.from_config(sc.synthesis.grid) if sc.synthesis.method == "grid" else None,
    )
    return {
        "lpv_ulm": DesignSpec(ulm=ulm, alpha_range=tuple(u.alpha_range) if u.schedule_alpha else None, **common),
        "lpv_only": DesignSpec(ulm=None, **common),
        "lpv_2dof": DesignSpec(ulm=None, measure_accel=True, **common),
    }


def synthesis_options(sc: Scenario) -> SynthesisOptions:
    """The solver's settings of the scenario's ``synthesis`` section: back-off, tolerances,
    Lyapunov bound and solver preset (the pole region is the design's, :func:`design_specs`).

    Every synthesis of a scenario, from the CLI or the library, takes its options from here.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.

    Examples
    --------
    >>> from ulmlpv.config.schema import Scenario
    >>> from ulmlpv.design.vehicle import synthesis_options
    >>> o = synthesis_options(Scenario.model_validate({"synthesis": {"gamma_backoff": 1.02}}))
    >>> o.gamma_backoff, o.solver_preset, o.tolerances["tol_feas"]
    (1.02, 'exact', 1e-09)
    """
    s = sc.synthesis
    t = s.tolerance
    kw = {"gamma_backoff": s.gamma_backoff, "solver_preset": s.solver_preset,
          "tolerances": {"tol_gap_abs": t, "tol_gap_rel": t, "tol_feas": t}}
    if s.lyapunov_bound is not None:
        kw["lyap_bound"] = s.lyapunov_bound
    return SynthesisOptions.from_kwargs(kw)


# ----------------------------------------------------------------------------- run time
def acceleration_mode(u: UlmConfig) -> str:
    """The ULM's acceleration signal: "raw" a_m, "filtered" a_m through G, or "estimated" G_f[v_m].

    Parameters
    ----------
    u : UlmConfig
        The scenario's ``ulm`` section.
    """
    if u.acceleration == "estimated":
        return "estimated"
    return "filtered" if u.filter.acceleration else "raw"


def ulm_filter(sc: Scenario) -> UlmFilter:
    """The scenario's filter G (:class:`ulmlpv.ulm.filters.UlmFilter`) at the controller sample time.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    f = sc.ulm.filter
    return UlmFilter(f.kind, f.tau, f.T, sc.simulation.controller_dt)


def pedal_lags(sc: Scenario, nm: NominalModel) -> tuple[float, float] | None:
    """The ULM's run-time pedal model: (T_throttle, T_brake) of the identified nominal model, s, or None.

    The synthesis model has the nominal model's one T in its place (the design model's own
    actuator, :func:`design_specs`): at frozen b the design cannot tell throttle from brake.

    Parameters
    ----------
    sc : Scenario
        The validated scenario (``ulm.pedal_model``).
    nm : NominalModel
        The identified nominal model (its step tests' lags in ``meta``).
    """
    if sc.ulm.pedal_model == "none":
        return None
    return identified_lags(nm.meta, nm.T)


def gain_tables(nm: NominalModel, kind: str) -> GainTables:
    """The nominal model's throttle and brake gain tables (N per % pedal) for the run-time kernel.

    Parameters
    ----------
    nm : NominalModel
        The identified nominal model.
    kind : str
        The gain characteristic (``nominal.gain_kind``).
    """
    U, V = np.meshgrid(nm.u_t, nm.v, indexing="ij")
    return GainTables(
        pedal=nm.u_t.copy(), speed=nm.v.copy(), throttle=np.asarray(nm.throttle_gain(U, V, kind), float),
        brake_pedal=nm.u_b.copy(), brake=np.asarray(nm.brake_gain(nm.u_b, kind), float),
    )


class _NomRef:
    """u_nomref(profile) for the kernel controllers (picklable)."""

    def __init__(self, nm):
        self.nm = nm

    def __call__(self, prof):
        return self.nm.u_nomref(prof.v, prof.a, prof.jerk)


def runtime_controllers(sc: Scenario, designs: Mapping[str, DesignResult], nm: NominalModel,
                        names: Sequence[str] | None = None) -> dict[str, KernelController]:
    """The kernel controllers of the comparison, by name (see :data:`CONTROLLERS`).

    Each is built by :func:`ulmlpv.design.runtime.runtime_controller`, which takes h and
    alpha from the design (a scheduled alpha: checks ``ulm.alpha`` against its range).

    Parameters
    ----------
    sc : Scenario
        The validated scenario (ulm, design, nominal and simulation sections are read).
    designs : dict of str to DesignResult
        By controller name (a tuned baseline has its own synthesis) or design name
        (:data:`DESIGN_OF`); the controller's own entry wins.
    nm : NominalModel
        The identified nominal model (gain tables, u_nomref, mass).
    names : list of str or None
        The controllers to build; None builds all of :data:`CONTROLLERS`.
    """
    names = list(names or CONTROLLERS)
    u = sc.ulm
    phi = lag_pole(sc.simulation.controller_dt, u.filter.kind, u.filter.tau) if u.filter.kind != "paper" else 0.0
    ulm = UlmRuntime(form=u.form, phi=phi, filter=ulm_filter(sc).discrete(), acceleration=acceleration_mode(u),
                     shift_hold=u.shift_hold_s, shift_release=u.shift_release_s,
                     alpha_gain_ratio=u.alpha_gain_ratio,
                     mass=nm.mass if u.alpha_gain_ratio is not None else 0.0, pedal_taus=pedal_lags(sc, nm))
    tables = gain_tables(nm, sc.nominal.gain_kind)
    common = dict(band=sc.design.brake_hysteresis_pct, u_floor=sc.nominal.gain_floor_pct,
                  gain_tau=sc.design.gain_schedule_tau_s)
    nomref = _NomRef(nm)
    out = {}
    for name in names:
        if name == "lpv_ulm":
            out[name] = runtime_controller(designs["lpv_ulm"], tables, ulm=ulm, alpha=u.alpha, name=name,
                                           u_nomref=nomref, **common)
        elif name in ("lpv_only", "lpv_ff", "lpv_2dof", "lpv_only_untuned"):
            d = designs[name] if name in designs else designs[DESIGN_OF[name]]
            ff = name in ("lpv_ff", "lpv_2dof")
            out[name] = runtime_controller(d, tables, name=name, add_ff=ff, u_nomref=nomref if ff else None, **common)
        elif name == "ip":
            out[name] = ip_controller(sc, tables, ulm)
        else:
            raise ConfigError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}")
    return out


def ip_controller(sc: Scenario, tables: GainTables, ulm: UlmRuntime) -> KernelController:
    """Fliess-Join iPI: u = G[u] + (a_ref - a_m + K_P e + K_I int e) / alpha, no nominal model.

    The same kernel with the ULM on (form "disturbance", u_nomref = 0, so the law is
    exactly the original iP one; alpha fixed, the gain tables' default floor) and a
    one-state PI as the "LPV" part (:func:`ulmlpv.design.runtime.ip_design`).

    Parameters
    ----------
    sc : Scenario
        The validated scenario (``ulm.ip_kp``, ``ulm.ip_ki``, ``ulm.alpha``, the sample time).
    tables : GainTables
        The nominal gain tables (N per % pedal) for the kernel's scheduling.
    ulm : UlmRuntime
        The scenario's run-time ULM settings; form and gain-following are overridden here.
    """
    u = sc.ulm
    ip_ulm = replace(ulm, form="disturbance", alpha_gain_ratio=None, mass=0.0, pedal_taus=None)  # model-free
    return runtime_controller(ip_design(u.ip_kp, u.ip_ki, u.alpha, sc.simulation.controller_dt), tables, ulm=ip_ulm,
                              band=sc.design.brake_hysteresis_pct)
