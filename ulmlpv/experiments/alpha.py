"""``ulm.alpha_auto``: the smallest alpha on a ladder that the LPV+ULM design accepts.

A small alpha makes the ULM loop fast, and on a plant it was not chosen for it can ask for closed
loop poles no controller can put inside the pole region: the pre-check refuses the design with a
hint (``ulm.alpha = 20 passes this check``). With ``ulm.alpha_auto: true`` every command that runs a
design climbs that ladder itself before its stage runs::

    ladder  alpha_k = ulm.alpha * ALPHA_STEP**k,  k = 0 .. ALPHA_STEPS  (m/s^2 per full pedal)
    accept  the first alpha_k whose LPV+ULM design passes the pre-check (a few small LMIs) and
            whose synthesis is verified (the cached synth stage: the command's own synthesis of
            LPV+ULM is then a cache hit)

and the command runs with that alpha (the iPI baseline, which shares alpha, included), as if
``ulm.alpha`` had been set to it: the same cache keys, and the run record's config says it.
Every refused rung is logged with its reason. ``ulm.alpha`` is where the ladder starts: the
paper's 5 by default, so a plant that accepts it runs at the paper's setting. The ladder reads
the cache even under ``--force`` (its entries are content-keyed); the command's own stages then
recompute as forced. ``tune-alpha`` does not climb it: it searches alpha itself.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ulmlpv.config.loader import LoadedScenario
from ulmlpv.design.lpv import precheck
from ulmlpv.design.vehicle import design_specs
from ulmlpv.errors import InfeasibleError, NumericalError
from ulmlpv.experiments.runs import Context
from ulmlpv.experiments.stages import identify, load_nominal, synth_stage

#: The ratio between neighbouring rungs of the ladder (sqrt 2: 5, 7.07, 10, 14.1, 20, ...).
ALPHA_STEP = 2.0 ** 0.5
#: Rungs above ``ulm.alpha`` (sqrt 2 ** 12 = 64: from 5 up to 320).
ALPHA_STEPS = 12
#: The largest alpha a scenario accepts (``ulm.alpha``'s bound): the ladder stops below it.
ALPHA_MAX = 1.0e4


@dataclass(frozen=True)
class AlphaChoice:
    """What :func:`resolve_alpha` found.

    Parameters
    ----------
    alpha : float
        The chosen alpha (m/s^2 per full pedal).
    refused : tuple of (float, str)
        The rungs below it and why each was refused (the pre-check's or the synthesis's message).
    """

    alpha: float
    refused: tuple[tuple[float, str], ...]

    def record(self) -> dict[str, object]:
        """The JSON record: the chosen alpha and the refused rungs."""
        return {"alpha": self.alpha, "refused": [{"alpha": a, "why": w} for a, w in self.refused]}


def ladder(start: float) -> list[float]:
    """The alphas :func:`resolve_alpha` tries, in order (4 significant digits).

    Parameters
    ----------
    start : float
        ``ulm.alpha``, the first rung.

    Examples
    --------
    >>> ladder(5.0)[:5]
    [5.0, 7.071, 10.0, 14.14, 20.0]
    >>> ladder(5000.0)
    [5000.0, 7071.0, 10000.0]
    """
    rungs = [float(f"{start * ALPHA_STEP ** k:.4g}") for k in range(ALPHA_STEPS + 1)]
    return [a for a in rungs if a <= ALPHA_MAX]


def with_alpha(loaded: LoadedScenario, alpha: float) -> LoadedScenario:
    """The scenario with ``ulm.alpha`` set and ``ulm.alpha_auto`` off (everything else unchanged):
    what a rung of the ladder, or any fixed alpha, runs as.

    Parameters
    ----------
    loaded : LoadedScenario
        The scenario.
    alpha : float
        The alpha (m/s^2 per full pedal).
    """
    sc = loaded.scenario
    sc = sc.model_copy(update={"ulm": sc.ulm.model_copy(update={"alpha": float(alpha), "alpha_auto": False})})
    return LoadedScenario(sc, loaded.path, loaded.raw, loaded.overrides, loaded.sources)


def choose_alpha(ctx: Context, loaded: LoadedScenario) -> AlphaChoice:
    """Climb the ladder of the module docstring.

    Parameters
    ----------
    ctx : Context
        Where to write and how (the identification and the synthesis are cached stages).
    loaded : LoadedScenario
        A scenario with ``ulm.alpha_auto`` on.

    Returns
    -------
    AlphaChoice
        The first accepted rung and the refused ones.

    Raises
    ------
    InfeasibleError
        No rung is accepted (the message lists each rung's reason).
    """
    ctx = replace(ctx, force=False)
    nm = load_nominal(identify(ctx, loaded))
    refused: list[tuple[float, str]] = []
    for a in ladder(loaded.scenario.ulm.alpha):
        trial = with_alpha(loaded, a)
        try:
            precheck(design_specs(trial.scenario, nm)["lpv_ulm"], "lpv_ulm")
            syn = synth_stage(ctx, trial, names=("lpv_ulm",))
        except NumericalError as exc:
            refused.append((a, exc.message))
            ctx.log(f"ulm.alpha_auto: alpha {a:g} refused: {exc.message}")
            continue
        if syn.summary["lpv_ulm"].get("verified"):
            ctx.log(f"ulm.alpha_auto: alpha {a:g}" + (f" ({len(refused)} smaller refused)" if refused else ""))
            return AlphaChoice(a, tuple(refused))
        refused.append((a, "the synthesis was not verified"))
    raise InfeasibleError(
        f"ulm.alpha_auto: no alpha from {loaded.scenario.ulm.alpha:g} to {ladder(loaded.scenario.ulm.alpha)[-1]:g} "
        "gives a verified LPV+ULM design; " + "; ".join(f"{a:g}: {w}" for a, w in refused[-3:]),
        hint="widen synthesis.pole_region (max_modulus) or start the ladder higher (ulm.alpha)",
        details={"refused": [{"alpha": a, "why": w} for a, w in refused]})


def resolve_alpha(ctx: Context, loaded: LoadedScenario) -> tuple[LoadedScenario, AlphaChoice | None]:
    """The scenario with ``ulm.alpha`` chosen and ``alpha_auto`` off when ``ulm.alpha_auto`` is on
    (unchanged otherwise), and the choice (None when there was none to make).

    Parameters
    ----------
    ctx : Context
        Where to write and how.
    loaded : LoadedScenario
        The scenario.
    """
    if not loaded.scenario.ulm.alpha_auto:
        return loaded, None
    choice = choose_alpha(ctx, loaded)
    return with_alpha(loaded, choice.alpha), choice
