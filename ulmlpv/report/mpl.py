"""matplotlib for the report layer: imported on first use (about a second), on the Agg backend."""

from __future__ import annotations

import threading

__all__ = ["preload_matplotlib", "pyplot"]


def preload_matplotlib() -> threading.Thread:
    """Import matplotlib on a background thread and return it (started).

    A stage that will draw starts this before its runs: the compiled runs release the GIL,
    so the import (about a second) overlaps them instead of following them.
    """
    th = threading.Thread(target=pyplot, name="ulmlpv-matplotlib-import", daemon=True)
    th.start()
    return th


def pyplot():
    """matplotlib.pyplot on the Agg backend (imported on first use: it costs about a second)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
