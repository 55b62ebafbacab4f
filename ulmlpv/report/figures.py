"""Figures: the paper's Figs. 2 and 5-8, event zooms and the tuning's Pareto picture (the design
plot is :mod:`ulmlpv.report.design_plot`).

Every function takes plain arrays, logged series or result objects, writes one PNG and returns
its path; matplotlib is imported only when a figure is drawn (Agg backend, no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ulmlpv.report.mpl import pyplot
from ulmlpv.simulation.events import upshift_times

#: Time series longer than twice this are drawn as per-bucket minima and maxima (:func:`envelope`).
PLOT_BUCKETS = 3000
#: Subplot margins of :func:`paper_figures` (figure fractions, 11 x 13 in, five stacked panels).
PAPER_FIGURE_MARGINS = {"left": 0.075, "right": 0.985, "bottom": 0.04, "top": 0.955, "hspace": 0.22}
#: The event zoom's margins: what tight_layout chose for it, fixed (tight_layout measured every label).
EVENT_FIGURE_MARGINS = {"left": 0.073, "right": 0.983, "bottom": 0.059, "top": 0.953, "hspace": 0.12}


def envelope(t, y, buckets: int = PLOT_BUCKETS):
    """(t, y) reduced to the minimum and the maximum of each of ``buckets`` equal runs of samples,
    in time order, for drawing (a line of more samples than pixels looks the same).

    A run of NaN samples (a signal that is not defined there, e.g. the throttle part while
    braking) stays NaN; signals of at most ``2 * buckets`` samples are returned unchanged.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times, s.
    y : ndarray, shape (n,)
        The signal.
    buckets : int
        Runs of samples kept as two points each.
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    n = len(t)
    if n <= 2 * buckets:
        return t, y
    size = n // buckets
    m = size * buckets
    T, Y = t[:m].reshape(buckets, size), y[:m].reshape(buckets, size)
    nan = np.isnan(Y)
    lo = np.argmin(np.where(nan, np.inf, Y), axis=1)
    hi = np.argmax(np.where(nan, -np.inf, Y), axis=1)
    rows = np.arange(buckets)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    tt = np.stack([T[rows, first], T[rows, second]], axis=1).ravel()
    yy = np.stack([Y[rows, first], Y[rows, second]], axis=1).ravel()
    yy[np.repeat(nan.all(axis=1), 2)] = np.nan
    return np.concatenate([tt, t[m:]]), np.concatenate([yy, y[m:]])


def paper_figures(path: Path, runs: dict[str, dict], title: str = "") -> Path:
    """Speed vs reference on top, then paper Figs. 5-8 for one profile.

    ``runs`` maps a controller name to its logged arrays (t, v_ref, v, e, u, u_lpv, u_ulm, u_ff).
    Fig. 5: throttle, LPV part vs ULM part; Fig. 6: brake, the same; Fig. 7: total inputs
    normalised to 1; Fig. 8: tracking error of every controller.

    Parameters
    ----------
    path : Path
        The PNG file.
    runs : dict
        Controller -> its logged arrays.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, axes = plt.subplots(5, 1, figsize=(11, 13), sharex=True)
    main = runs.get("lpv_ulm") or next(iter(runs.values()))
    t = main["t"]
    axes[0].plot(*envelope(t, main["v_ref"] * 3.6), "k--", lw=1, label="reference")
    for name, r in runs.items():
        axes[0].plot(*envelope(r["t"], r["v"] * 3.6), lw=1, label=name)
    axes[0].set_ylabel("speed (km/h)")
    u = main["u"]
    ulm = main.get("u_ulm", np.zeros_like(u)) + main.get("u_ff", np.zeros_like(u))
    lpv = main.get("u_lpv", np.zeros_like(u))
    thr = u > 0
    brk = u < 0
    axes[1].plot(*envelope(t, np.where(thr, lpv, np.nan)), "tab:blue", lw=1, label="LPV part")
    axes[1].plot(*envelope(t, np.where(thr, ulm, np.nan)), "tab:red", lw=1, label="ULM part")
    axes[1].set_ylabel("throttle parts (%)")
    axes[1].set_title("Fig. 5: throttle position", fontsize=9)
    axes[2].plot(*envelope(t, np.where(brk, -lpv, np.nan)), "tab:blue", lw=1, label="LPV part")
    axes[2].plot(*envelope(t, np.where(brk, -ulm, np.nan)), "tab:red", lw=1, label="ULM part")
    axes[2].set_ylabel("brake parts (%)")
    axes[2].set_title("Fig. 6: brake position", fontsize=9)
    axes[3].plot(*envelope(t, np.clip(u, 0, 100) / 100), "tab:green", lw=1, label="throttle")
    axes[3].plot(*envelope(t, np.clip(-u, 0, 100) / 100), "tab:purple", lw=1, label="brake")
    axes[3].set_ylabel("normalised input")
    axes[3].set_title("Fig. 7: control inputs", fontsize=9)
    for name, r in runs.items():
        axes[4].plot(*envelope(r["t"], r["e"]), lw=1, label=name)
    axes[4].set_ylabel("v_ref - v (m/s)")
    axes[4].set_title("Fig. 8: tracking error", fontsize=9)
    axes[4].set_xlabel("time (s)")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    if title:
        fig.suptitle(title)
    fig.subplots_adjust(**PAPER_FIGURE_MARGINS)  # fixed: tight_layout measured every label (~0.5 s)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def alpha_curve(path: Path, alphas, mae, cost, chosen: float | None = None, oscillating=None) -> Path:
    """Paper Fig. 2: tracking error and cost against alpha.

    Parameters
    ----------
    path : Path
        The PNG file.
    alphas : array_like
        The evaluated alphas.
    mae : array_like
        MAE at each (m/s; NaN for a failed one).
    cost : array_like
        J at each (NaN for a failed one).
    chosen : float, optional
        The chosen alpha (a dotted line).
    oscillating : array_like of bool, optional
        Which evaluations oscillated or diverged (crosses).
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    order = np.argsort(alphas)
    a = np.asarray(alphas)[order]
    ax.semilogx(a, np.asarray(mae)[order], "o-", label="MAE (m/s)")
    ax2 = ax.twinx()
    ax2.semilogx(a, np.asarray(cost)[order], "s--", color="tab:orange", label="cost J (eq. 16)")
    if oscillating is not None:
        osc = np.asarray(oscillating)[order]
        ax.semilogx(a[osc], np.asarray(mae)[order][osc], "x", color="r", ms=10, label="oscillating/diverged")
    failed = a[~np.isfinite(np.asarray(mae, float)[order])]
    for i, af in enumerate(failed):
        ax.axvline(af, color="0.6", ls="--", label="no verified controller / diverged" if i == 0 else None)
    if chosen is not None:
        ax.axvline(chosen, color="k", ls=":", label=f"chosen alpha {chosen:.3g}")
    ax.set_xlabel("alpha (m/s^2 per full pedal)")
    ax.set_ylabel("MAE (m/s)")
    ax2.set_ylabel("J")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def alpha_filter_curves(path: Path, curves: dict, chosen: tuple | None = None, label: str = "T_i") -> Path:
    """Paper Fig. 2 over the filter's T_i: J(alpha) and MAE(alpha), one curve per T_i.

    Parameters
    ----------
    path : Path
        The PNG file.
    curves : dict
        T_i (s) -> (alphas, J, MAE) array_likes (NaN where the point failed or diverged).
    chosen : tuple of float, optional
        The chosen (alpha, T_i): a marker on its J curve.
    label : str
        Name of the T_i setting in the legend.
    """
    plt = pyplot()
    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for T, (a, J, m) in sorted(curves.items()):
        o = np.argsort(a)
        a = np.asarray(a, float)[o]
        ax[0].semilogx(a, np.asarray(J, float)[o], "o-", label=f"{label} = {T:g} s")
        ax[1].semilogx(a, np.asarray(m, float)[o], "o-", label=f"{label} = {T:g} s")
    if chosen is not None:
        ca, cT = chosen
        a, J, _m = curves[cT]
        ax[0].semilogx([ca], [np.asarray(J, float)[list(a).index(ca)]], "k*", ms=14,
                       label=f"chosen: alpha {ca:.3g}, {label} {cT:g} s")
    ax[0].set_ylabel("cost J (eq. 16)")
    ax[1].set_ylabel("MAE (m/s)")
    ax[1].set_xlabel("alpha (m/s^2 per full pedal)")
    for x in ax:
        x.grid(True, which="both", alpha=0.3)
        x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def event_zoom(path: Path, series: dict, t0: float, t1: float, title: str = "") -> Path:
    """A shift or launch event zoomed to [t0, t1] s for every controller.

    Panels: speed (reference and true, m/s); pedal parts of LPV+ULM (command before the actuation
    layer, applied pedal, u_LPV, u_ULM, %) and the applied pedal of the others; gear with the
    TCU's shift flag; the ULM estimate Delta_hat (m/s^2) with the hold flag. ``series`` maps a
    controller name to its logged columns (:class:`ulmlpv.simulation.closed_loop.SimResult` data).

    Parameters
    ----------
    path : Path
        The PNG file.
    series : dict
        Controller -> its logged columns.
    t0 : float
        Start of the window (s).
    t1 : float
        End of the window (s).
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    first = True
    for name, d in series.items():
        t = np.asarray(d["t"])
        sel = (t >= t0) & (t <= t1)
        if first:
            ax[0].plot(t[sel], np.asarray(d["v_ref"])[sel], "k--", lw=1, label="v_ref")
            ax[2].step(t[sel], np.asarray(d["gear"])[sel], "k", where="post", label="gear")
            if "shift" in d:
                ax[2].fill_between(t[sel], 0, np.asarray(d["shift"])[sel] * np.nanmax(d["gear"]), step="post",
                                   color="0.85", label="shift in progress")
            first = False
        ax[0].plot(t[sel], np.asarray(d["v"])[sel], lw=1, label=name)
        ax[1].plot(t[sel], np.asarray(d["u"])[sel], lw=1.2 if name == "lpv_ulm" else 0.7, label=f"{name}: applied")
        if name == "lpv_ulm":
            for col, lab in (("u_cmd", "command"), ("u_lpv", "u_LPV"), ("u_ulm", "u_ULM")):
                if col in d:
                    ax[1].plot(t[sel], np.asarray(d[col])[sel], lw=0.7, ls=":", label=f"lpv_ulm: {lab}")
        if "delta_hat" in d and name in ("lpv_ulm", "ip"):
            ax[3].plot(t[sel], np.asarray(d["delta_hat"])[sel], lw=0.8, label=f"{name}: Delta_hat")
            if "ulm_hold" in d:
                ax[3].fill_between(t[sel], 0, np.asarray(d["ulm_hold"])[sel], step="post", alpha=0.2,
                                   label=f"{name}: estimate held")
    ax[1].axhline(0, color="k", lw=0.5)
    labels = ["speed (m/s)", "pedal (%) +throttle / -brake", "gear", "Delta_hat (m/s^2)"]
    for a, lab in zip(ax, labels):
        a.set_ylabel(lab)
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    ax[-1].set_xlabel("t (s)")
    fig.suptitle(title)
    fig.subplots_adjust(**EVENT_FIGURE_MARGINS)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def pareto_figure(path: Path, tuned: dict, title: str = "") -> Path:
    """MAE against pedal activity: LPV+ULM over alpha, each LPV baseline over its weight grid.

    ``tuned`` is the tune-baseline summary (``points``, ``lpv_ulm``, ``chosen``, ``pedal_cap``).
    The chosen point of each baseline is circled; the dashed line is the pedal-activity cap.

    Parameters
    ----------
    path : Path
        The PNG file.
    tuned : dict
        The tune-baseline summary.
    title : str
        The figure's title.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.8))
    colors = {"lpv_only": "tab:blue", "lpv_ff": "tab:green", "lpv_2dof": "tab:purple"}
    for c, ch in tuned["chosen"].items():
        pts = sorted((p[c]["pedal_activity"], p[c]["mae"], p["z1_corner"], p["z2_level"])
                      for p in tuned["points"] if p[c]["ok"])
        if not pts:
            continue
        x, y = [q[0] for q in pts], [q[1] for q in pts]
        ax.plot(x, y, "o-", color=colors.get(c, "k"), label=f"{c} (W_z1 corner k, W_z2 grid)", ms=4)
        for q in pts:
            several_z2 = len({p["z2_level"] for p in tuned["points"]}) > 1
            ax.annotate(f"k={q[2]:g}" + (f", W_z2={q[3]:g}" if several_z2 else ""),
                        (q[0], q[1]), fontsize=6, textcoords="offset points", xytext=(3, 3))
        ax.plot([ch["pedal_activity"]], [ch["mae"]], "o", mfc="none", ms=12, color=colors.get(c, "k"))
    u = sorted((r["pedal_activity"], r["mae"], r["alpha"]) for r in tuned["lpv_ulm"] if r["ok"])
    if u:
        ax.plot([q[0] for q in u], [q[1] for q in u], "s-", color="tab:red", label="lpv_ulm (alpha)")
        for q in u:
            ax.annotate(f"alpha={q[2]:g}", (q[0], q[1]), fontsize=6, textcoords="offset points", xytext=(3, -9))
    ax.axvline(tuned["pedal_cap"], ls="--", color="0.5", lw=0.8, label="pedal-activity cap")
    ax.set_xlabel("pedal activity mean |du/dt| (%/s)")
    ax.set_ylabel("MAE (m/s)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def event_figures(folder: Path, series: dict, title: str) -> list[Path]:
    """``shift.png`` (the first upshift of the LPV+ULM run, -2 .. +3 s) and, when the run starts
    from standstill, ``launch.png`` (its first 8 s), for the controllers in ``series``.

    Parameters
    ----------
    folder : Path
        Where to write the PNGs.
    series : dict
        Controller -> its logged columns.
    title : str
        Title stem of the figures.
    """
    out = []
    d = series.get("lpv_ulm") or next(iter(series.values()))
    ups = upshift_times(d["t"], d["gear"])
    if len(ups):
        out.append(event_zoom(Path(folder) / "shift.png", series, ups[0] - 2.0, ups[0] + 3.0,
                              title=f"{title}: upshift at {ups[0]:.1f} s"))
    if len(d["v_ref"]) and abs(float(d["v_ref"][0])) < 0.5:
        out.append(event_zoom(Path(folder) / "launch.png", series, float(d["t"][0]), float(d["t"][0]) + 8.0,
                              title=f"{title}: launch"))
    return out
