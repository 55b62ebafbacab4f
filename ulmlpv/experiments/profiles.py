"""What a stage runs on: typed profile specs, with the seeds of each run, and the profiles they make.

A spec names one run's reference profile and its noise seed. Seeds come from the scenario's
root seed by position (:func:`~ulmlpv.experiments.parallel.run_seeds`)::

    seeds      = run_seeds(seed, n_random + n_files)
    random i   : profile seed seeds[i],          noise seed run_seeds(seeds[i], 1)[0]
    file j     : noise seed run_seeds(seeds[n_random + j], 1)[0]        (one run)
    file j, r  : noise seed run_seeds(seeds[n_random + j], repeats)[r]  (repeats over noise)

A run's noise seed is a child of its own seed, so the profile and the noise are independent
streams, and every controller of a comparison sees the same profile and the same noise.
Each spec's :meth:`canonical` form is the tuple earlier versions used (``("random", index,
profile_seed, noise_seed)``, ``("file", path[, repeat], noise_seed)``).
"""

from __future__ import annotations

from dataclasses import dataclass

from ulmlpv.config.schema import Scenario
from ulmlpv.errors import ConfigError
from ulmlpv.experiments.parallel import run_seeds
from ulmlpv.simulation.profiles import Profile, drive_cycle, random_profile


@dataclass(frozen=True)
class RandomSpec:
    """One seeded random reference profile (``random-<index>``) and the noise seed of its run.

    Parameters
    ----------
    index : int
        Position among the scenario's random profiles; names the profile ``random-<index>``.
    profile_seed : int
        Seed of the profile generator (:func:`ulmlpv.simulation.profiles.random_profile`).
    noise_seed : int
        Seed of the run's sensor noise.
    """

    index: int
    profile_seed: int
    noise_seed: int

    def canonical(self) -> tuple:
        """The spec as the plain tuple ``("random", index, profile_seed, noise_seed)``."""
        return ("random", self.index, self.profile_seed, self.noise_seed)


@dataclass(frozen=True)
class CycleSpec:
    """One drive-cycle file (a ``simulation.files`` entry) and the noise seed of its run.

    Parameters
    ----------
    path : str
        The ``simulation.files`` entry: a ``t_s,v_kmh`` CSV path or a shipped cycle name.
    noise_seed : int
        Seed of the run's sensor noise.
    repeat : int or None
        Which repeat over noise seeds this run is (``compare`` runs each cycle
        ``compare.runs`` times); None for a cycle run once.
    """

    path: str
    noise_seed: int
    repeat: int | None = None

    def canonical(self) -> tuple:
        """The spec as the plain tuple ``("file", path, noise_seed)`` or ``("file", path, repeat, noise_seed)``."""
        if self.repeat is None:
            return ("file", self.path, self.noise_seed)
        return ("file", self.path, self.repeat, self.noise_seed)


ProfileSpec = RandomSpec | CycleSpec


def profile_specs(sc: Scenario, count: int | None = None, cycle_repeats: int = 1) -> list[ProfileSpec]:
    """The runs of a scenario: its random profiles, then its drive cycles (see the module docstring).

    Parameters
    ----------
    sc : Scenario
        The validated scenario (``seed``, ``simulation.random.count``, ``simulation.files``).
    count : int, optional
        Number of random profiles instead of ``simulation.random.count``.
    cycle_repeats : int
        Runs per drive cycle, each with its own noise seed (the first repeat's seed is the
        one a single run gets).

    Returns
    -------
    list of RandomSpec and CycleSpec
        In run order.

    Raises
    ------
    ConfigError
        When there is nothing to run.
    """
    n = sc.simulation.random.count if count is None else count
    files = list(sc.simulation.files)
    seeds = run_seeds(sc.seed, n + len(files))
    specs: list[ProfileSpec] = [RandomSpec(i, s, run_seeds(s, 1)[0]) for i, s in enumerate(seeds[:n])]
    if cycle_repeats <= 1:
        specs += [CycleSpec(f, run_seeds(s, 1)[0]) for f, s in zip(files, seeds[n:])]
    else:
        specs += [CycleSpec(f, z, j) for f, s in zip(files, seeds[n:])
                  for j, z in enumerate(run_seeds(s, cycle_repeats))]
    if not specs:
        raise ConfigError("no profiles: no random profiles requested and simulation.files is empty")
    return specs


def make_profile(sc: Scenario, spec: ProfileSpec) -> Profile:
    """The reference profile of a spec, on the controller's sample grid.

    Parameters
    ----------
    sc : Scenario
        The validated scenario (``simulation.controller_dt`` and the ``simulation.random`` limits).
    spec : RandomSpec or CycleSpec
        Which profile.
    """
    h = sc.simulation.controller_dt
    if isinstance(spec, RandomSpec):
        r = sc.simulation.random
        return random_profile(spec.profile_seed, duration=r.duration_s, dt=h, v_min=r.v_min, v_max=r.v_max,
                              a_max=r.a_max, jerk_max=r.jerk_max, hold_min=r.hold_min_s, hold_max=r.hold_max_s,
                              name=f"random-{spec.index}")
    return drive_cycle(spec.path, dt=h, max_span_s=sc.simulation.max_profile_s)


def with_random_count(sc: Scenario, count: int, files: list[str] | None = None) -> Scenario:
    """The scenario with ``count`` random profiles (and, if given, these ``simulation.files``).

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    count : int
        The new ``simulation.random.count``.
    files : list of str, optional
        The new ``simulation.files``; None keeps the scenario's.
    """
    update: dict = {"random": sc.simulation.random.model_copy(update={"count": count})}
    if files is not None:
        update["files"] = files
    return sc.model_copy(update={"simulation": sc.simulation.model_copy(update=update)})


def compare_scenario(sc: Scenario) -> Scenario:
    """The scenario ``compare`` runs on: ``compare.runs`` random profiles plus ``simulation.files``.

    Parameters
    ----------
    sc : Scenario
        The validated scenario.
    """
    return with_random_count(sc, sc.compare.runs)
