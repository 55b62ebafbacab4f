"""The experiments: the cached pipeline stages behind the CLI, layered one way.

Each module imports only those above it in this list:


============== ==============================================================
artefacts      the files each cache stage must contain
cache          the content-addressed artefact cache (keys, atomic publish, locks)
runs           run records and the stage runner (:class:`~ulmlpv.experiments.runs.Context`)
inputs         input files by content hash (for the keys and the record)
parallel       independent tasks, serial / process pool / Dask, seeds by position
statistics     reductions with paired bootstrap intervals, pedal activity, switches
effort         effort-matched reductions on a pedal-activity frontier
profiles       typed profile specs (RandomSpec, CycleSpec) and the profiles they make
truth          the changed truth plant of a robustness case
tasks          one closed-loop run as a typed task (SimTask) and its summary
batch          many tasks, batched through the compiled loop where the plant allows
failures       failed runs: which, why, the hint, the evidence kept
preflight      every cheap check of a command before anything is written
stages         identify, synth, simulate (typed results)
summary        per-controller means and reductions of a comparison
robustness     compare --robustness: truth plant changed, models fixed
baselines      tune-baseline: each LPV baseline's own weights
tuning         tune-alpha: Algorithm 1, a bounded minimiser, a sweep
compare        compare: LPV+ULM against its baselines
============== ==============================================================

Renderings (tables, markdown, figures) live in :mod:`ulmlpv.report`, which the stages call
with plain data.
"""
