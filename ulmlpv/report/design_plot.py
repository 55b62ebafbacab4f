"""The design plot: the weights as Bode magnitudes against the achieved closed-loop maps over a grid of rho.

A synthesis entry holds this plot, so this module (and what it imports) is part of a synthesis's
cache key, and the rest of the report layer is not (:data:`ulmlpv.experiments.cache.STAGE_CODE`).
The frozen closed loops come from :func:`ulmlpv.design.lpv.closed_loop_at`: nothing is recomputed here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ulmlpv.config.schema import WeightsConfig
from ulmlpv.design.lpv import closed_loop_at
from ulmlpv.design.weights import tf_eval
from ulmlpv.report.mpl import pyplot

__all__ = ["design_plot"]

#: Magnitudes below this are drawn at it (exact zeros: the ULM's feedforward inverts the reference exactly).
MAGNITUDE_FLOOR = 1e-8
#: Frequency grid of the design plot (rad/s): decades and points.
FREQ_DECADES = (-3, 3)
FREQ_POINTS = 160
#: Subplot margins of the design plot (figure fractions).
DESIGN_PLOT_MARGINS = {"left": 0.045, "right": 0.99, "bottom": 0.12, "top": 0.93, "wspace": 0.2}


def _state_response(A, B, w):
    """(jw I - A)^-1 B at every frequency of ``w`` (rad/s), shape (len(w), n, nu): one stacked solve."""
    n = A.shape[0]
    return np.linalg.solve(1j * w[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (len(w), *B.shape)))


def design_plot(path: Path, designs: dict, weights_cfg: WeightsConfig) -> Path:
    """Weights as Bode magnitude against the achieved closed-loop maps over a grid of rho.

    Panels: |e / w| (w the reference and the disturbance inputs) against gamma/|W_z1|;
    |u_LPV / w| (noise, disturbance) against gamma/|W_z2|; sigma_max(T_zw) against gamma.

    Parameters
    ----------
    path : Path
        The PNG file.
    designs : dict
        Name -> (DesignResult, plant_at(rho) -> GeneralisedPlant, grid), grid an (n, npar)
        array of frozen scheduling points.
    weights_cfg : WeightsConfig
        The scenario's weights (W_z1, W_z2 are drawn).
    """
    plt = pyplot()
    w = np.logspace(*FREQ_DECADES, FREQ_POINTS)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    W1 = np.abs(tf_eval(weights_cfg.W_z1.num, weights_cfg.W_z1.den, w))
    W2 = np.abs(tf_eval(weights_cfg.W_z2.num, weights_cfg.W_z2.den, w))
    colors = {"lpv_ulm": "tab:red", "lpv_only": "tab:blue"}
    for name, (d, pa, grid) in designs.items():
        c = colors.get(name, "k")
        for k, rho in enumerate(grid):
            loop = closed_loop_at(d, pa(rho), rho)
            X = _state_response(loop.A, loop.B, w)  # every map below is a row times X
            G = loop.C @ X + loop.D
            sv = np.linalg.svd(G, compute_uv=False)[:, 0]
            floor = MAGNITUDE_FLOOR
            lab = name if k == 0 else None
            e, uc = loop.e_row @ X, loop.u_row @ X  # the tracking error and u_LPV over [x; xk]
            for col, ls, what in ((0, "-", "w_r"), (2, ":", "w_d")):
                axes[0].loglog(w, np.maximum(np.abs(e[:, col]), floor), c, ls=ls, alpha=0.35,
                               label=f"{name} from {what}" if k == 0 else None)
            for col, ls, what in ((1, "-", "w_n"), (2, ":", "w_d")):
                axes[1].loglog(w, np.maximum(np.abs(uc[:, col]), floor), c, ls=ls, alpha=0.35,
                               label=f"{name} from {what}" if k == 0 else None)
            axes[2].semilogx(w, sv, c, alpha=0.35, label=lab)
        axes[0].loglog(w, d.gamma / W1, c, ls="--", lw=2, label=f"gamma/|W_z1| ({name})")
        axes[1].loglog(w, d.gamma / W2, c, ls="--", lw=2, label=f"gamma/|W_z2| ({name})")
        axes[2].axhline(d.gamma, color=c, ls="--", lw=2, label=f"gamma {d.gamma:.3g} ({name})")
    axes[0].set_title("tracking error |e / w| (reference, disturbance)")
    axes[1].set_title("LPV output |u_LPV / w| (noise, disturbance)")
    axes[2].set_title("sigma_max T_zw over the grid")
    for ax in axes:
        ax.set_xlabel("rad/s")
        ax.minorticks_off()  # minor log ticks were most of the figure's cost (a tick is several artists)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.subplots_adjust(**DESIGN_PLOT_MARGINS)  # fixed: tight_layout measured every log tick label (~1 s)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
