"""The default of every synthesis knob a scenario can set, in one place.

The scenario schema's ``synthesis`` section (:class:`ulmlpv.config.schema.SynthesisConfig`) and
the library's :class:`ulmlpv.synthesis.SynthesisOptions` both read their defaults from here:
a controller designed from Python with no options and one designed by ``ulmlpv synth`` from a
scenario that sets none are computed with the same settings (``ulmlpv config show`` prints a
scenario's). They are the settings of a general H-infinity problem: the controller close to the
optimum, Clarabel's iterative refinement on. The vehicle designs choose two others in the base
scenario the shipped scenarios extend, ``configs/default.yaml``: ``gamma_backoff: 1.02`` and
``solver_preset: no_refinement`` (docs/method.md, section 6).

Examples
--------
>>> from ulmlpv import defaults
>>> defaults.GAMMA_BACKOFF, defaults.SOLVER_PRESET, defaults.TOLERANCE
(1.003, 'exact', 1e-09)
"""

from __future__ import annotations

__all__ = ["GAMMA_BACKOFF", "SOLVER_PRESET", "TOLERANCE", "LYAPUNOV_BOUND", "GRID_CHECK_POINTS"]

#: The controller is computed at this multiple of the optimal gamma (SB10AD's gamma within 0.5 %).
GAMMA_BACKOFF = 1.003
#: Named Clarabel settings of the two full-LMI solves (:data:`ulmlpv.synthesis.chain.STAGE_TOLERANCE_PRESETS`):
#: ``"exact"`` keeps Clarabel's iterative refinement on.
SOLVER_PRESET = "exact"
#: Clarabel's gap (absolute and relative) and feasibility tolerances of every solve; tighter does
#: not help, the limit is the conditioning of the LMIs at the optimum.
TOLERANCE = 1e-9
#: ``X, Y <= LYAPUNOV_BOUND I`` in the bounded-Lyapunov step of the fallback chain (scaled, balanced
#: coordinates).
LYAPUNOV_BOUND = 1e6
#: Points per scheduling axis of the a-posteriori check of a polytopic controller inside its box.
GRID_CHECK_POINTS = 5
