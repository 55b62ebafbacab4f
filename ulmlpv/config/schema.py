"""Scenario schema: pydantic v2 models, strict (``extra="forbid"``, no NaN/inf).

A scenario is one YAML file (optionally ``extends:`` a file in ``configs/``).
Each top-level section is read by the stages named in its docstring; the
artefact cache keys a stage on exactly the sections it reads
(:data:`STAGE_SECTIONS`), so editing ``compare.runs`` does not invalidate a
synthesis.

Units are SI unless a field name says otherwise (``_kmh``, ``_pct``).
The pedal is the signed pedal position in percent, u in [-100, 100]
(u > 0 throttle, u < 0 brake).
"""

from __future__ import annotations

import math
import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator

from ulmlpv import defaults
from ulmlpv.errors import ConfigError

SCHEMA_VERSION = 1

#: The longest profile by default, s: random profiles' durations are bounded by it, profile files'
#: spans by ``simulation.max_profile_s`` (this by default; WLTC is 1800 s).
MAX_PROFILE_S = 1.0e4
PositiveTime = Annotated[float, Field(gt=0.0, le=1.0e4)]


def _types_in(ann: Any) -> set[type]:
    """The plain types an annotation admits (through Optional, unions, Annotated and Literal)."""
    if isinstance(ann, type):
        return {ann}
    origin = get_origin(ann)
    if origin is Literal:
        return {type(a) for a in get_args(ann)}
    if origin is Annotated:
        return _types_in(get_args(ann)[0])
    if origin in (Union, types.UnionType):
        return set().union(*(_types_in(a) for a in get_args(ann)))
    return set()


def _no_coercion(ann: Any, value: Any) -> None:
    """Refuse what pydantic's lax mode would convert silently: a boolean or a string where a
    number belongs (``seed: true`` ran as seed 1, ``seed: "5"`` as 5), a non-boolean where a
    boolean belongs; list items alike."""
    origin = get_origin(ann)
    if origin in (list, tuple) and isinstance(value, (list, tuple)):
        args = [a for a in get_args(ann) if a is not Ellipsis]
        for i, v in enumerate(value):
            if args:
                _no_coercion(args[min(i, len(args) - 1)], v)
        return
    kinds = _types_in(ann)
    numeric = bool(kinds & {int, float})
    if numeric and isinstance(value, bool) and bool not in kinds:
        raise ValueError(f"expected a number, got the boolean {str(value).lower()}")
    if numeric and isinstance(value, str) and str not in kinds:
        try:
            float(value)
            hint = " (write it without quotes)"
        except ValueError:
            hint = ""
        raise ValueError(f"expected a number, got the string {value!r}{hint}")
    if kinds == {bool} and not isinstance(value, bool):
        raise ValueError(f"expected true or false, got {value!r}")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_default=True)

    @field_validator("*", mode="before")
    @classmethod
    def _strict_scalars(cls, value: Any, info: ValidationInfo) -> Any:
        if info.field_name is not None:
            _no_coercion(cls.model_fields[info.field_name].annotation, value)
        return value


# --------------------------------------------------------------------------- vehicle
class SensorConfig(_Strict):
    """Measurement chain of the CAN-bus signals the controller sees."""

    speed_noise_std: float = Field(0.02, ge=0.0, le=10.0, description="m/s, white")
    accel_noise_std: float = Field(0.05, ge=0.0, le=50.0, description="m/s^2, white")
    speed_quantum: float = Field(0.01, ge=0.0, le=1.0, description="m/s, 0 = none")
    accel_quantum: float = Field(0.01, ge=0.0, le=1.0, description="m/s^2, 0 = none")
    delay_s: float = Field(0.01, ge=0.0, le=1.0, description="transport delay, s")

    def live_keys(self) -> list[str]:
        """The keys that add something to the plant's measurements (non-zero), in field order."""
        return [k for k in type(self).model_fields if getattr(self, k) != 0.0]


class RoadConfig(_Strict):
    grade_pct: float = Field(0.0, ge=-30.0, le=30.0, description="road grade, percent")
    wind_mps: float = Field(0.0, ge=-40.0, le=40.0, description="head wind (+) m/s")
    mu: float = Field(1.0, gt=0.0, le=1.5, description="road friction scale")


class FmuInputs(_Strict):
    """The FMU's pedal inputs: real variables of causality input, 0..``*_scale`` for 0..100 % pedal."""

    throttle: str = Field(min_length=1, description="input variable driven by the throttle")
    brake: str = Field(min_length=1, description="input variable driven by the brake")
    throttle_scale: float = Field(1.0, gt=0.0, le=1.0e6, description="the input's value at full throttle")
    brake_scale: float = Field(1.0, gt=0.0, le=1.0e6, description="the input's value at full brake")


class FmuOutputs(_Strict):
    """The FMU's measurements: real (or integer) variables of causality output."""

    speed: str = Field(min_length=1, description="speed, m/s")
    acceleration: str = Field(min_length=1, description="longitudinal acceleration as an accelerometer, m/s^2")
    gear: str | None = Field(None, min_length=1, description="engaged gear (default: 1)")
    engine_speed: str | None = Field(None, min_length=1, description="engine speed, rad/s (default: 0)")
    shift: str | None = Field(None, min_length=1, description="1 while the gearbox shifts (default: 0)")


class FmuPlantConfig(_Strict):
    """A co-simulation FMU (FMI 2.0) as the truth plant (``pip install 'ulmlpv[fmi]'``)."""

    fmu: str = Field(min_length=1, description="the .fmu file (relative to the scenario file)")
    inputs: FmuInputs
    outputs: FmuOutputs
    parameters: dict[str, float] = Field(default_factory=dict, description="start values set before initialisation")
    start_speed: str = Field(min_length=1, description="the parameter that sets the start speed (m/s), or "
                             "'snapshot': drive up to each speed once and restore the FMU's state")
    mass: str | float = Field(description="the parameter that holds the mass, or the mass in kg")
    v_max: float = Field(50.0, gt=0.0, le=150.0, description="top speed, m/s (the divergence limit is 1.5 v_max)")
    models_sensors: bool = Field(False, description="the FMU's outputs already carry its sensors' delay and noise: "
                                 "ulmlpv then adds none (vehicle.sensors must be zero)")


class VehicleConfig(_Strict):
    """The truth plant. Read by: synth (identification), simulate, compare, tune-alpha."""

    preset: str = Field("sedan", min_length=1, description="name from ulmlpv.vehicle.presets()")
    plant: Annotated[str, Field(pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")] | FmuPlantConfig | None = Field(
        None,
        description="user plant 'module:Class' (runs with your rights), or an FMU (a mapping with 'fmu:'); "
        "overrides preset",
    )
    payload_kg: float = Field(0.0, ge=0.0, le=5000.0)
    plant_timeout_s: float | None = Field(
        None, gt=0.0, le=3600.0, description="a user plant's reset/step call that takes longer is a fault "
        "(exit 3), s; null = no limit")
    sensors: SensorConfig = SensorConfig()
    road: RoadConfig = RoadConfig()

    @model_validator(mode="after")
    def _sensors_once(self):
        if isinstance(self.plant, FmuPlantConfig) and self.plant.models_sensors:
            live = self.sensors.live_keys()
            if live:
                raise ValueError(f"vehicle.plant.models_sensors: the FMU models its sensors, so vehicle.sensors must "
                                 f"add none; set {', '.join('vehicle.sensors.' + k for k in live)} to 0")
        return self


# --------------------------------------------------------------------------- nominal
class NominalConfig(_Strict):
    """Nominal model (paper eqs. 10-15). Read by: synth, simulate."""

    source: Literal["identify", "config"] = "identify"
    file: str | None = Field(None, description="nominal model JSON (source: config), as NominalModel.save writes")
    actuator_T: float | None = Field(None, gt=0.0, le=10.0, description="s; None = identified")
    mass_kg: float | None = Field(None, gt=0.0, le=1.0e5, description="None = the preset's")
    include_rolling_resistance: bool = False
    gain_kind: Literal["secant", "slope"] = "secant"
    gain_floor_pct: float = Field(5.0, gt=0.0, lt=100.0, description="gains looked up at |u| >= this, %")

    @model_validator(mode="after")
    def _file(self):
        if self.source == "config" and not self.file:
            raise ValueError("source: config needs file: (a nominal model JSON)")
        return self


# --------------------------------------------------------------------------- ULM
class FilterConfig(_Strict):
    """The causal filter G applied to the applied pedal and to u_nomref (and the acceleration).

    ``delay``: one sample; ``lag``: 1/(tau s + 1); ``paper``: the paper's eq. 18 family with T,
    low-pass 1/(T^2 s^2 + 2 T s + 1) and derivative G_f(s) = s/(T^2 s^2 + 2 T s + 1). Each
    discretised exactly (ZOH) with the one-sample delay of paper Fig. 4.
    """

    kind: Literal["delay", "lag", "paper"] = "lag"
    tau: PositiveTime = Field(0.1, description="lag time constant, s (kind=lag)")
    T: PositiveTime = Field(0.05, description="the paper's T_i, s (kind=paper)")
    acceleration: bool = Field(
        False, description="pass the measured acceleration (and a_ref) through the same G, as the paper does")


class UlmConfig(_Strict):
    """Error-based ultra-local model (paper §2, docs/method.md §3). Read by: synth, simulate."""

    alpha: float = Field(
        5.0, gt=0.0, le=1.0e4, description="m/s^2 per full pedal (pedal normalised to [-1, 1], as the paper's Fig. 7)"
    )
    alpha_auto: bool = Field(
        False, description="climb from alpha by factors of sqrt 2 to the first alpha whose LPV+ULM design passes "
                           "the pre-check and verifies (ulmlpv.experiments.alpha); alpha is the ladder's start")
    form: Literal["feedforward", "disturbance"] = "feedforward"
    filter: FilterConfig = FilterConfig()
    acceleration: Literal["measured", "estimated"] = Field(
        "measured", description="ydot for the ULM: the accelerometer, or G_f on the measured speed (needs "
                                "filter.kind: paper; it sees the grade, an accelerometer does not)")
    schedule_alpha: bool = False
    alpha_range: tuple[float, float] = (2.0, 20.0)
    alpha_gain_ratio: float | None = Field(
        None, gt=0.0, le=100.0,
        description="alpha follows the pedal gain in use: alpha = ratio * 100 b/m (m/s^2 per full pedal), so the "
                    "ULM loop gain b/(m alpha) is 1/ratio in every gear, throttle and brake; None = fixed alpha",
    )
    shift_hold_s: float | None = Field(
        None, ge=0.0, le=5.0,
        description="hold the ULM estimate while the gearbox shifts (CAN flag or gear change) and this long "
                    "after, s; None = not shift-aware",
    )
    shift_release_s: float = Field(
        0.0, ge=0.0, le=5.0,
        description="after the shift hold, ramp the estimate linearly back onto the live one over this long, s "
                    "(0 = a step: what the filters saw of the shift enters u_ULM at once); needs shift_hold_s",
    )
    pedal_model: Literal["none", "identified"] = Field(
        "none", description="the ULM's model of the pedal: 'identified' puts the identified actuator lag (throttle "
                            "and brake side apart, nominal step tests) in front of G's two pedal inputs at run time "
                            "and the nominal model's T in the synthesis model; 'none' = G reads the pedal itself",
    )
    ip_kp: float = Field(1.0, ge=0.0, le=100.0, description="iP/iPI baseline: K_P, 1/s")
    ip_ki: float = Field(0.25, ge=0.0, le=100.0, description="iP/iPI baseline: K_I, 1/s^2 (0 = iP)")

    @model_validator(mode="after")
    def _range(self):
        lo, hi = self.alpha_range
        if not (0.0 < lo < hi):
            raise ValueError(f"alpha_range must satisfy 0 < low < high, got {list(self.alpha_range)}")
        if self.acceleration == "estimated" and self.filter.kind != "paper":
            raise ValueError("acceleration: estimated needs filter.kind: paper (G_f = s/(T^2 s^2 + 2 T s + 1))")
        if self.schedule_alpha and self.alpha_gain_ratio is not None:
            raise ValueError("schedule_alpha and alpha_gain_ratio exclude each other (alpha is scheduled by "
                             "1/alpha in the box, or follows the pedal gain b)")
        if self.alpha_auto and (self.schedule_alpha or self.alpha_gain_ratio is not None):
            raise ValueError("alpha_auto chooses a fixed alpha: it excludes schedule_alpha and alpha_gain_ratio")
        if self.shift_release_s > 0.0 and self.shift_hold_s is None:
            raise ValueError("shift_release_s ramps the estimate back in after a shift hold: it needs shift_hold_s")
        return self


# --------------------------------------------------------------------------- design
class TransferFunction(_Strict):
    """A SISO weight num(s)/den(s), coefficients in descending powers of s."""

    num: list[float] = Field(min_length=1, max_length=12)
    den: list[float] = Field(min_length=1, max_length=12)

    @model_validator(mode="after")
    def _proper(self):
        if all(c == 0.0 for c in self.den):
            raise ValueError("den must not be all zeros")
        if len(_strip(self.num)) > len(_strip(self.den)):
            raise ValueError("weight must be proper (deg num <= deg den)")
        return self


def _strip(c: list[float]) -> list[float]:
    i = 0
    while i < len(c) - 1 and c[i] == 0.0:
        i += 1
    return c[i:]


class WeightsConfig(_Strict):
    """Weights of Fig. 3 (docs/method.md §5). A weight with ``num: [0]`` switches its input off.

    W_ref   reference model: unit input -> v_ref (m/s); relative degree >= 3 so that
            a_ref and jerk exist inside the generalised plant.
    W_z1    on the tracking error v_ref - v (near-integral).
    W_z2    on the LPV controller output u_LPV (% pedal).
    W_n     speed-measurement noise (m/s), high-pass.
    W_d     acceleration disturbance (m/s^2): grade, model error.
    W_unomref  error of the nominal inverse u_nomref (% pedal).
    W_ydotref  error of the reference acceleration used by the ULM (m/s^2).
    W_grade    road grade as g sin(grade) (m/s^2): enters dv/dt, not the accelerometer
               (static; 0 = the design does not model the grade).
    W_na       accelerometer noise (m/s^2), seen only by the 2-DOF baseline (static).
"""

    W_ref: TransferFunction = TransferFunction(num=[1.0], den=[0.125, 0.75, 1.5, 1.0])
    W_z1: TransferFunction = TransferFunction(num=[0.5, 0.5], den=[1.0, 0.005])
    W_z2: TransferFunction = TransferFunction(num=[0.01], den=[1.0])
    W_n: TransferFunction = TransferFunction(num=[0.05, 0.005], den=[1.0, 10.0])
    W_d: TransferFunction = TransferFunction(num=[0.3], den=[1.0])
    W_unomref: TransferFunction = TransferFunction(num=[1.0], den=[1.0])
    W_ydotref: TransferFunction = TransferFunction(num=[0.05], den=[1.0])
    W_grade: TransferFunction = TransferFunction(num=[0.0], den=[1.0])
    W_na: TransferFunction = TransferFunction(num=[0.05], den=[1.0])

    def check_shapes(self) -> None:
        """The shapes docs/method.md §5 requires beyond each weight being proper: W_ref of relative
        degree >= :data:`MIN_REF_RELATIVE_DEGREE` (so that a_ref and the jerk exist), and the
        weights of :data:`STATIC_WEIGHTS` static gains.

        Raises
        ------
        ConfigError
            (exit 2) naming the weight.
        """
        if _relative_degree(self.W_ref) < MIN_REF_RELATIVE_DEGREE:
            raise ConfigError(
                "design.weights.W_ref: relative degree must be >= 3 so that a_ref and the jerk exist",
                hint="for example num: [1], den: [0.125, 0.75, 1.5, 1] = 1/(0.5 s + 1)^3",
            )
        for name in STATIC_WEIGHTS:
            if len(_strip(getattr(self, name).den)) > 1:
                raise ConfigError(f"design.weights.{name}: must be a static gain (num: [k], den: [1])")


#: W_ref's least relative degree: v_ref, a_ref and the jerk come out of its states.
MIN_REF_RELATIVE_DEGREE = 3
#: The weights that must be static gains (the generalised plant has no states for them).
STATIC_WEIGHTS = ("W_d", "W_unomref", "W_ydotref", "W_grade", "W_na")
#: The relative degree of a zero weight (it has no output at all).
ZERO_WEIGHT_DEGREE = 10**6


def _relative_degree(tf: TransferFunction) -> int:
    """deg den - deg num of a weight; :data:`ZERO_WEIGHT_DEGREE` for a zero numerator."""
    if all(c == 0.0 for c in tf.num):
        return ZERO_WEIGHT_DEGREE
    return len(_strip(tf.den)) - len(_strip(tf.num))


class DesignConfig(_Strict):
    """Generalised plant and scheduling box. Read by: synth."""

    weights: WeightsConfig = WeightsConfig()
    speed_range: tuple[float, float] = Field((1.0, 40.0), description="P_d box, m/s")
    input_filter_tau: PositiveTime = Field(0.05, description="s; >= a few controller samples")
    brake_hysteresis_pct: float = Field(0.5, ge=0.0, le=10.0)
    gain_schedule_tau_s: float = Field(
        0.0, ge=0.0, le=5.0,
        description="run time: the pedal gain b that schedules the LPV matrices follows a rise at once and a fall "
                    "through a first-order lag of this time constant, s (0 = no lag); the throttle and brake gains "
                    "differ 2-3x, and unfiltered the matrices jump when the pedal changes side")

    @model_validator(mode="after")
    def _range(self):
        lo, hi = self.speed_range
        if not (0.0 <= lo < hi):
            raise ValueError(f"speed_range must satisfy 0 <= v_min < v_max, got {list(self.speed_range)}")
        return self


# --------------------------------------------------------------------------- synthesis
class PoleRegionConfig(_Strict):
    min_decay: float = Field(0.0, ge=0.0, le=1.0e4, description="Re(s) < -min_decay, 1/s")
    max_modulus: float | None = Field(None, gt=0.0, le=1.0e7, description="|s| < r, rad/s; None = 0.5/h")
    min_damping: float = Field(0.0, ge=0.0, lt=1.0)


#: Scheduling parameters a grid design can name (``synthesis.grid``): the pedal gain, the
#: speed, and 1/alpha of a design scheduled over alpha.
GRID_PARAMETERS = ("b", "P_d", "inv_alpha")


class GridSynthesisConfig(_Strict):
    """The grid method (``synthesis.method: grid``, :func:`ulmlpv.synthesis.hinfsyn_grid`).

    The Lyapunov matrix that varies is affine in the parameters of ``basis`` (each divided by
    its upper bound); a parameter left out of ``basis`` may vary arbitrarily fast (its rate
    never enters the LMIs), one in it needs a finite ``rate_bounds`` entry.
    """

    points: dict[str, int] = Field(
        default_factory=lambda: {"b": 2, "P_d": 3, "inv_alpha": 3},
        description="design grid points per scheduling parameter (>= 2; parameters of the design not named get 2)")
    basis: list[str] = Field(default_factory=lambda: ["P_d"],
                             description="parameters the varying Lyapunov matrix is affine in (besides 1)")
    rate_bounds: dict[str, float] = Field(
        default_factory=lambda: {"P_d": 4.0},
        description="|d rho/dt| bound of each basis parameter, in its units per second (P_d: m/s^2)")
    constant: Literal["X", "Y"] = Field(
        "Y", description="which Lyapunov matrix is held constant: then the controller needs no rho_dot")
    table_factor: int = Field(
        2, ge=1, le=10, description="run-time table: each design-grid interval split into this many (1 = the grid)")
    dense_factor: int = Field(3, ge=2, le=10, description="a-posteriori frozen-loop check: intervals split this much")

    @model_validator(mode="after")
    def _names(self):
        named = (("points", list(self.points)), ("basis", self.basis), ("rate_bounds", list(self.rate_bounds)))
        for what, names in named:
            bad = [n for n in names if n not in GRID_PARAMETERS]
            if bad:
                raise ValueError(f"synthesis.grid.{what}: unknown scheduling parameter {bad[0]!r} "
                                 f"(one of {', '.join(GRID_PARAMETERS)})")
        for n, k in self.points.items():
            if not 2 <= k <= 25:
                raise ValueError(f"synthesis.grid.points.{n} = {k}: give 2 to 25 points per parameter")
        if len(set(self.basis)) != len(self.basis):
            raise ValueError(f"synthesis.grid.basis repeats a parameter: {self.basis}")
        for n in self.basis:
            if n not in self.rate_bounds:
                raise ValueError(f"synthesis.grid.basis contains {n!r} but synthesis.grid.rate_bounds has no bound "
                                 f"for it: a parameter of the Lyapunov basis needs a finite rate bound (leave "
                                 f"it out of the basis to treat its rate as unbounded)")
        for n, r in self.rate_bounds.items():
            if not (math.isfinite(r) and 0.0 <= r <= 1.0e6):
                raise ValueError(f"synthesis.grid.rate_bounds.{n} = {r}: give a finite bound >= 0")
            if n not in self.basis:
                raise ValueError(f"synthesis.grid.rate_bounds.{n} is given but {n!r} is not in synthesis.grid.basis "
                                 f"(a rate bound only matters for a basis parameter)")
        return self


class SynthesisConfig(_Strict):
    """LMI synthesis options (docs/method.md §6), their defaults those of :mod:`ulmlpv.defaults`. Read by: synth.

    ``method`` and ``grid`` enter the cache key only when ``method`` is ``grid``
    (:func:`ulmlpv.config.loader.section`), so polytopic scenarios keep their keys.
    """

    gamma_backoff: float = Field(defaults.GAMMA_BACKOFF, ge=1.0, le=10.0)
    lyapunov_bound: float | None = Field(defaults.LYAPUNOV_BOUND, gt=0.0, le=1.0e12,
                                         description="null: the library's default, the same 1e6")
    pole_region: PoleRegionConfig = PoleRegionConfig()
    grid_points: int = Field(defaults.GRID_CHECK_POINTS, ge=2, le=50,
                             description="per scheduling axis, a-posteriori check")
    tolerance: float = Field(defaults.TOLERANCE, gt=0.0, le=1e-2,
                             description="Clarabel gap and feasibility tolerances")
    solver_preset: Literal["exact", "no_refinement", "early_stop"] = Field(
        defaults.SOLVER_PRESET, description="exact (default): Clarabel's iterative refinement on; "
        "no_refinement (configs/default.yaml, the vehicle scenarios'): refinement off in the two full-LMI "
        "solves, about 1.3-2x faster on the vehicle designs (gamma within 0.04 % of exact's; a solve that "
        "stops numerically is retried with it on); early_stop: the full-LMI gamma solve stopped at a 1e-6 "
        "gap (ulmlpv.synthesis.chain)")
    method: Literal["polytopic", "grid"] = Field(
        "polytopic", description="polytopic: quadratic Lyapunov function on the box vertices; grid: "
        "parameter-dependent Lyapunov function on a grid with rate bounds (synthesis.grid)")
    grid: GridSynthesisConfig = GridSynthesisConfig()


# --------------------------------------------------------------------------- simulation
class RandomProfilesConfig(_Strict):
    count: int = Field(10, ge=0, le=100000)
    duration_s: float = Field(120.0, gt=0.0, le=MAX_PROFILE_S, description="s")
    v_min: float = Field(5.0, ge=0.0, le=100.0, description="m/s")
    v_max: float = Field(30.0, gt=0.0, le=100.0, description="m/s")
    a_max: float = Field(1.5, gt=0.0, le=15.0, description="m/s^2")
    jerk_max: float = Field(2.0, gt=0.0, le=100.0, description="m/s^3")
    hold_min_s: PositiveTime = 5.0
    hold_max_s: PositiveTime = 20.0

    @model_validator(mode="after")
    def _order(self):
        if self.v_min >= self.v_max:
            raise ValueError(f"v_min must be below v_max, got v_min={self.v_min}, v_max={self.v_max}")
        if self.hold_min_s > self.hold_max_s:
            raise ValueError(f"hold_min_s must not exceed hold_max_s, got {self.hold_min_s} > {self.hold_max_s}")
        return self


class ActuationConfig(_Strict):
    """Actuation layer between every controller and the pedals (:mod:`ulmlpv.simulation.actuation`)."""

    enabled: bool = False
    command_tau: float = Field(0.0, ge=0.0, le=2.0, description="command filter time constant, s (0 = none)")
    brake_on_pct: float = Field(3.0, ge=0.0, le=50.0, description="brake engages below -this, %")
    brake_off_pct: float = Field(1.0, ge=0.0, le=50.0, description="brake releases above -this, %")
    throttle_on_pct: float = Field(0.5, ge=0.0, le=50.0, description="throttle engages above this, %")
    throttle_off_pct: float = Field(0.0, ge=0.0, le=50.0, description="throttle releases below this, %")
    throttle_rate_up: float = Field(200.0, gt=0.0, le=1.0e6, description="%/s")
    throttle_rate_down: float = Field(300.0, gt=0.0, le=1.0e6, description="%/s")
    brake_rate_up: float = Field(200.0, gt=0.0, le=1.0e6, description="%/s")
    brake_rate_down: float = Field(300.0, gt=0.0, le=1.0e6, description="%/s")
    tip_out_brake_delay_s: float = Field(
        0.0, ge=0.0, le=1.0,
        description="tip-out interlock: no brake within this long of the throttle's release, s (0 = none); "
                    "until then the car coasts",
    )

    @model_validator(mode="after")
    def _hysteresis(self):
        if self.brake_off_pct > self.brake_on_pct or self.throttle_off_pct > self.throttle_on_pct:
            raise ValueError("actuation: the release threshold (*_off_pct) must not exceed the engage "
                             "threshold (*_on_pct)")
        return self


class SimulationConfig(_Strict):
    """Closed loop and reference profiles. Read by: simulate, compare, tune-alpha."""

    plant_dt: float = Field(0.001, gt=0.0, le=0.1, description="s")
    controller_dt: float = Field(0.01, gt=0.0, le=1.0, description="s, multiple of plant_dt")
    random: RandomProfilesConfig = RandomProfilesConfig()
    files: list[str] = Field(default_factory=list, description="t_s,v_kmh CSV files")
    max_profile_s: float = Field(
        MAX_PROFILE_S, gt=0.0, le=1.0e5, description="longest time span of a profile file, s: a longer one is refused "
        "by the pre-flight (its samples, series and memory grow with the span; WLTC is 1800 s)")
    actuation: ActuationConfig = ActuationConfig()
    controllers: list[Literal["lpv_ulm", "lpv_only", "lpv_ff", "lpv_2dof", "ip"]] = Field(
        default_factory=lambda: ["lpv_ulm", "lpv_only"], min_length=1
    )

    @model_validator(mode="after")
    def _rates(self):
        ratio = self.controller_dt / self.plant_dt  # inf for a subnormal plant_dt: round() would raise
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"controller_dt must be a whole multiple of plant_dt, got {self.controller_dt} / {self.plant_dt}"
            )
        return self


class BootstrapConfig(_Strict):
    resamples: int = Field(2000, ge=100, le=1000000)
    confidence: float = Field(0.95, gt=0.5, lt=1.0)


class CompareConfig(_Strict):
    """Monte Carlo comparison (docs/method.md §7). Read by: compare."""

    runs: int = Field(20, ge=0, le=100000, description="seeded random profiles (0: only simulation.files)")
    baselines: list[Literal["lpv_only", "lpv_ff", "lpv_2dof", "ip", "lpv_only_untuned"]] = Field(
        default_factory=lambda: ["lpv_only", "lpv_ff", "ip"], min_length=1
    )
    tuned_baselines: bool = Field(
        False, description="LPV baselines use the weights tune-baseline chose for each (else LPV+ULM's weights)"
    )
    bootstrap: BootstrapConfig = BootstrapConfig()


class TuneBaselineConfig(_Strict):
    """Tuning of each LPV baseline's own weights. Read by: tune-baseline, compare.

    Coarse grid: W_z1 = (0.5 s + k)/(s + k/100) for k in ``z1_corner`` (1/s; the default weights
    have k = 0.5) times W_z2 = level for level in ``z2_level`` times the pole region's radius scaled
    by ``region_scale``; every point a cached synthesis. Each baseline gets the verified point of
    least mean MAE on the tuning runs whose pedal activity (and that of every run: no divergence, no
    oscillation) stays within the cap. An axis given more than one value is searched: where a
    baseline's best point lies at its edge the search widens it, and around the best point it
    refines until the neighbours are within ``resolution`` of each other (at most ``search_rounds``
    rounds). An axis given one value is fixed.
    """

    controllers: list[Literal["lpv_only", "lpv_ff", "lpv_2dof"]] = Field(
        default_factory=lambda: ["lpv_only", "lpv_ff", "lpv_2dof"], min_length=1
    )
    z1_corner: list[float] = Field(default_factory=lambda: [0.5, 2.0, 8.0, 16.0], min_length=1, max_length=20)
    z2_level: list[float] = Field(default_factory=lambda: [0.01], min_length=1, max_length=10)
    region_scale: list[float] = Field(
        default_factory=lambda: [1.0], min_length=1, max_length=10,
        description="multiples of the pole region's radius (synthesis.pole_region.max_modulus, or 0.5/h)")
    pedal_cap: float | None = Field(
        None, gt=0.0, le=1.0e4, description="%/s; None = pedal_cap_ratio x LPV+ULM's own pedal activity on the "
        "tuning runs")
    pedal_cap_ratio: float = Field(1.0, gt=0.0, le=100.0,
                                   description="the cap over LPV+ULM's own pedal activity (when pedal_cap is None)")
    cap_unmet: Literal["error", "least_active"] = Field(
        "error", description="when no admissible point of a baseline meets the cap: error (exit 3, with the "
        "figures) or least_active (that baseline gets its least active admissible point, said in the report)")
    resolution: float = Field(2.0, gt=1.0, le=100.0,
                              description="finest ratio between neighbouring values of a searched axis")
    search_rounds: int = Field(4, ge=0, le=20, description="rounds of widening and refinement; 0 = the grid only")
    runs: int = Field(5, ge=1, le=1000, description="tuning random profiles")
    seed: int = Field(424242, ge=0, le=2**63 - 1,
                      description="root seed of the tuning profiles (not the scenario's seed)")
    ulm_alphas: list[float] = Field(
        default_factory=list, max_length=20, description="extra alphas for LPV+ULM's effort curve (Pareto figure)"
    )

    @model_validator(mode="after")
    def _grid(self):
        if any(k <= 0 for k in self.z1_corner) or any(x <= 0 for x in self.z2_level) \
                or any(x <= 0 for x in self.region_scale):
            raise ValueError("z1_corner, z2_level and region_scale values must be > 0")
        if any(a <= 0 for a in self.ulm_alphas):
            raise ValueError("ulm_alphas must be > 0")
        return self


class TuneAlphaConfig(_Strict):
    """alpha tuning (paper Algorithm 1, docs/method.md §8). Read by: tune-alpha."""

    method: Literal["algorithm1", "bounded", "grid"] = "algorithm1"
    alpha0: float = Field(5.0, gt=0.0, le=1.0e4)
    delta_alpha: float | Literal["auto"] = Field(
        "auto", description="step size of eq. 17; auto: the Newton step on log(alpha), from the same differences "
                    "for the first step and from a parabola fitted to every evaluation after it")
    fd_step: float = Field(0.15, gt=0.0, lt=1.0, description="relative finite-difference step")
    max_steps: int = Field(10, ge=1, le=1000)
    gamma_w: float = Field(10.0, ge=0.0, le=1.0e6, description="weight of |e| in eq. 16")
    bounds: tuple[float, float] = (1.0, 50.0)
    grid: list[float] = Field(default_factory=lambda: [1, 2, 3, 5, 8, 12, 20, 35], max_length=200)
    filter_grid: list[float] = Field(
        default_factory=list, max_length=50,
        description="T_i of the ULM filter (s; ulm.filter.tau for kind lag, ulm.filter.T for kind paper): with "
                    "method grid, J is evaluated on every (alpha, T_i) of grid x filter_grid; empty = T_i fixed")
    runs: int = Field(5, ge=1, le=10000)

    @model_validator(mode="after")
    def _bounds(self):
        lo, hi = self.bounds
        if not (0.0 < lo < hi):
            raise ValueError(f"bounds must satisfy 0 < low < high, got {list(self.bounds)}")
        if self.delta_alpha != "auto" and not (0.0 < self.delta_alpha <= 1.0e4):
            raise ValueError(f"delta_alpha must be 'auto' or in (0, 1e4], got {self.delta_alpha}")
        if any(a <= 0 for a in self.grid):
            raise ValueError("every grid alpha must be > 0")
        if any(not (0.0 < T <= 1.0e4) for T in self.filter_grid):
            raise ValueError("every filter_grid T_i must be in (0, 1e4] s")
        if self.filter_grid and self.method != "grid":
            raise ValueError("filter_grid tunes (alpha, T_i) on a grid: it needs method: grid (or --grid)")
        return self


class GradeStep(_Strict):
    at_s: float = Field(ge=0.0, le=1.0e5, description="time of the step, s")
    to_pct: float = Field(ge=-30.0, le=30.0, description="grade after the step, percent")


class RobustnessCase(_Strict):
    """One truth-plant change; the nominal model and the controllers stay those of the scenario."""

    preset: str | None = Field(None, min_length=1, description="another truth-plant preset")
    payload_kg: float | None = Field(None, ge=0.0, le=5000.0)
    grade_pct: float | None = Field(None, ge=-30.0, le=30.0)
    grade_step: GradeStep | None = None
    mu: float | None = Field(None, gt=0.0, le=1.5)
    brake_fade: float | None = Field(None, gt=0.0, le=1.0, description="brake torque scale (0.7 = 30 % fade)")
    accel_noise_std: float | None = Field(None, ge=0.0, le=50.0, description="m/s^2")
    accel_bias: float | None = Field(None, ge=-5.0, le=5.0, description="accelerometer offset, m/s^2")
    fmu_parameters: dict[str, float] | None = Field(
        None, max_length=100, description="an FMU plant's parameter start values for this case (e.g. {mass: 1800})")


class RobustnessConfig(_Strict):
    """``compare --robustness``: the cases, each run on ``runs`` random profiles (evaluation seeds)."""

    runs: int = Field(10, ge=1, le=10000)
    cases: dict[str, RobustnessCase] = Field(default_factory=dict, max_length=50)


# --------------------------------------------------------------------------- scenario
class Scenario(_Strict):
    """A whole experiment. ``extends`` is resolved by the loader and not kept."""

    name: str = Field("scenario", min_length=1, max_length=200)
    description: str = ""
    seed: int = Field(0, ge=0, le=2**63 - 1)
    vehicle: VehicleConfig = VehicleConfig()
    nominal: NominalConfig = NominalConfig()
    ulm: UlmConfig = UlmConfig()
    design: DesignConfig = DesignConfig()
    synthesis: SynthesisConfig = SynthesisConfig()
    simulation: SimulationConfig = SimulationConfig()
    compare: CompareConfig = CompareConfig()
    tune_alpha: TuneAlphaConfig = TuneAlphaConfig()
    tune_baseline: TuneBaselineConfig = TuneBaselineConfig()
    robustness: RobustnessConfig = RobustnessConfig()

    @model_validator(mode="after")
    def _tuning_seed(self):
        if self.tune_baseline.seed == self.seed:
            raise ValueError(f"tune_baseline.seed must differ from seed ({self.seed}): the baselines are tuned on "
                             "profiles distinct from the evaluation profiles")
        return self

    @model_validator(mode="after")
    def _timing(self):
        """Checks across sections: filters that run inside the controller need a few samples."""
        h = self.simulation.controller_dt
        if self.design.input_filter_tau < 2 * h:
            raise ValueError(
                f"design.input_filter_tau = {self.design.input_filter_tau} s is below two controller samples "
                f"(simulation.controller_dt = {h} s); the input filter runs inside the controller"
            )
        if self.ulm.filter.kind == "lag" and self.ulm.filter.tau < h:
            raise ValueError(
                f"ulm.filter.tau = {self.ulm.filter.tau} s is below the controller sample time "
                f"(simulation.controller_dt = {h} s); give tau >= 5 h (the LPV+ULM design needs the filter's mode "
                f"inside the pole region, |s| < 0.5/h by default)"
            )
        if self.ulm.filter.kind == "paper" and self.ulm.filter.T < h:
            raise ValueError(
                f"ulm.filter.T = {self.ulm.filter.T} s is below the controller sample time "
                f"(simulation.controller_dt = {h} s)"
            )
        if self.ulm.schedule_alpha:
            lo, hi = self.ulm.alpha_range
            if not lo <= self.ulm.alpha <= hi:
                raise ValueError(
                    f"ulm.alpha = {self.ulm.alpha} is outside ulm.alpha_range {[lo, hi]} (ulm.schedule_alpha is on)"
                )
        return self


#: Which scenario sections each stage reads (and is cache-keyed on).
STAGE_SECTIONS: dict[str, tuple[str, ...]] = {
    "identify": ("vehicle", "nominal"),
    "synth": ("vehicle", "nominal", "ulm", "design", "synthesis", "simulation.controller_dt"),
    "synth-lpv_only": ("vehicle", "nominal", "design", "synthesis", "simulation.controller_dt"),
    "synth-lpv_2dof": ("vehicle", "nominal", "design", "synthesis", "simulation.controller_dt"),
    "simulate": ("vehicle", "nominal", "ulm", "design.gain_schedule_tau_s", "simulation", "seed"),
    "compare": ("vehicle", "nominal", "ulm", "design.gain_schedule_tau_s", "simulation", "compare", "seed"),
    "tune-alpha": ("vehicle", "nominal", "ulm", "design", "synthesis", "simulation", "tune_alpha", "seed"),
    "robustness": ("vehicle", "nominal", "ulm", "design.gain_schedule_tau_s", "simulation", "compare", "robustness",
                   "seed"),
    "tune-baseline": ("vehicle", "nominal", "ulm", "design", "synthesis", "simulation", "tune_baseline"),
    "export-fmu": ("vehicle", "nominal", "ulm", "design.gain_schedule_tau_s", "simulation", "seed"),
}
