"""Exception hierarchy and the one place where exceptions become exit codes.

Exit codes (documented in the README):

====  =====================================================================
0     success
1     a gate failed (for example ``compare --fail-below``)
2     usage or configuration error (bad scenario, unknown key, missing file)
3     numerical failure (infeasible synthesis, solver failure, failed
      verification, divergent simulation)
4     internal error (a bug: please report it with the run record)
130   interrupted (SIGINT)
====  =====================================================================

Every class also derives from the built-in exception a caller would catch for the same
kind of failure (as python-control's ``ControlDimension`` is a ``ValueError``): a bad
scenario is a ``ValueError``, a numerical failure a ``RuntimeError``.
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_GATE = 1
EXIT_USAGE = 2
EXIT_NUMERICAL = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130


class UlmlpvError(Exception):
    """Base class of every error ulmlpv raises on purpose."""

    exit_code = EXIT_INTERNAL

    def __init__(self, message: str, *, hint: str | None = None, details: dict | None = None):
        super().__init__(message)
        self.message = message
        self.hint = hint
        self.details = details or {}

    def render(self) -> str:
        """The message, with the hint on its own line when there is one."""
        text = self.message
        if self.hint:
            text += f"\n  hint: {self.hint}"
        return text


class ConfigError(UlmlpvError, ValueError):
    """A scenario or override is invalid. Raised before anything is written."""

    exit_code = EXIT_USAGE


class UsageError(UlmlpvError, ValueError):
    """A command line that cannot be carried out as given."""

    exit_code = EXIT_USAGE


class NumericalError(UlmlpvError, RuntimeError):
    """Synthesis, verification or simulation failed for numerical reasons."""

    exit_code = EXIT_NUMERICAL


class InfeasibleError(NumericalError):
    """No controller exists, with a certificate checked independently of the solver (a mode no
    controller can move: uncontrollable or unobservable, outside the region; ``details``
    names it)."""


class UndecidedError(NumericalError):
    """The solver stopped without a solution and nothing proves there is none: whether a
    controller exists is unknown (``details["status"]`` is the solver's status)."""


class VerificationError(NumericalError):
    """A solver result did not pass the independent a-posteriori check."""


class DivergenceError(NumericalError):
    """A closed-loop simulation left the physical range."""


class PlantError(ConfigError):
    """A user plant class that cannot be imported, built, reset or stepped (found before any work)."""


class PlantFault(NumericalError):
    """A user plant that failed during a simulation (raised, or returned a bad measurement).

    ``details["traceback"]`` holds the user code's traceback (saved in the run folder).
    """


class WorkerLost(UlmlpvError, RuntimeError):
    """A worker process died in the middle of a task (killed by a signal, out of memory).

    The tasks finished before it are kept where their stage caches them; rerunning the command
    continues from there.
    """

    exit_code = EXIT_NUMERICAL


class CacheError(UlmlpvError, RuntimeError):
    """A cache entry is corrupt or cannot be written."""

    exit_code = EXIT_INTERNAL


def exit_code_for(exc: BaseException) -> int:
    """Map any exception to the documented exit code.

    Parameters
    ----------
    exc : BaseException
        The exception that ended a command.
    """
    if isinstance(exc, KeyboardInterrupt):
        return EXIT_INTERRUPTED
    if isinstance(exc, UlmlpvError):
        return exc.exit_code
    return EXIT_INTERNAL
