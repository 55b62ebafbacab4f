"""The comparison's renderings: the terminal table, the rich table and ``report.md``.

Each takes the plain ``compare.json`` document (:func:`ulmlpv.experiments.summary.summarise`
plus ``tuning``) and returns text or table data; nothing here computes a number.
"""

from __future__ import annotations

from ulmlpv.config.schema import Scenario
from ulmlpv.report.fields import METRICS, reduction_key
from ulmlpv.report.format import bases, effort_cell, matched_cell, md_table, metric_value, reduction_cell

#: What each controller is, for the setting table of ``report.md``.
DESCRIPTIONS = {
    "lpv_ulm": "LPV + error-based ULM (synthesised on the extended plant)",
    "lpv_only": "LPV-only (no ULM: the paper's baseline)",
    "lpv_ff": "LPV-only + nominal feedforward u_nomref",
    "lpv_2dof": "2-DOF LPV measuring v_ref - v_m and a_ref - a_m, + nominal feedforward u_nomref",
    "ip": "Fliess-Join iPI (no LPV part, no nominal model)",
    "lpv_only_untuned": "LPV-only with LPV+ULM's weights (untuned)",
}
#: Short names of the baselines, for the headline table.
BASELINE_NAMES = {
    "lpv_only": "LPV-only",
    "lpv_ff": "LPV + nominal feedforward",
    "lpv_2dof": "2-DOF LPV (measures a_ref - a_m) + feedforward",
    "ip": "Fliess-Join iPI (model-free)",
    "lpv_only_untuned": "LPV-only with LPV+ULM's weights (untuned)",
}
#: Row titles of the metrics, with units.
LABELS = {"mae": "MAE (m/s)", "rms": "RMS (m/s)", "max": "max |e| (m/s)", "outside_band": "outside band (%)",
          "pedal_activity": "pedal activity (%/s)", "switches": "throttle/brake switches"}
#: Column widths of the terminal table: metric titles, then one column per controller.
LABEL_WIDTH = 26
VALUE_WIDTH = 17


def rich_table(res: dict) -> dict:
    """The metrics table as data for a rich table on a terminal (:func:`ulmlpv.report.rich.print_rich`).

    Parameters
    ----------
    res : dict
        The ``compare.json`` document.

    Returns
    -------
    dict
        ``{title, columns, rows, footer}``.
    """
    names = res["controllers"]
    rows = [[LABELS[m], *(metric_value(m, res["metrics"][n][m]) for n in names)] for m in METRICS]
    footer = [f"vs {b}: MAE {reduction_cell(res[reduction_key(b)], 'mae')} ({effort_cell(res[reduction_key(b)])})"
              for b in bases(res)]
    return {"title": f"{res['n_runs']} runs, {100 * res['confidence']:.0f} % paired bootstrap CI",
            "columns": ["metric", *names], "rows": rows, "footer": footer}


def table_text(res: dict) -> str:
    """The comparison as fixed-width text: metric means, reductions, drive cycles, effort-matched figures.

    Parameters
    ----------
    res : dict
        The ``compare.json`` document.
    """
    names = res["controllers"]
    lines = [f"{res['n_runs']} random-profile runs; reductions of LPV+ULM with {100 * res['confidence']:.0f} % "
             "bootstrap CI", ""]
    lines.append(f"{'metric':<{LABEL_WIDTH}}" + "".join(f"{n:>{VALUE_WIDTH}}" for n in names))
    for m in METRICS:
        lines.append(f"{LABELS[m]:<{LABEL_WIDTH}}"
                     + "".join(f"{metric_value(m, res['metrics'][n][m]):>{VALUE_WIDTH}}" for n in names))
    lines.append("")
    for b in bases(res):
        r = res[reduction_key(b)]
        lines.append(f"vs {b:<9} MAE {reduction_cell(r, 'mae')}   RMS {reduction_cell(r, 'rms')}   "
                     f"max {reduction_cell(r, 'max')}   {effort_cell(r)}")
    for cyc, g in (res.get("cycles") or {}).items():
        lines.append(f"{cyc} ({g['n_runs']} runs): " + "; ".join(
            f"vs {b} MAE {reduction_cell(g.get(reduction_key(b)), 'mae')}" for b in bases(res)))
    em = (res.get("tuning") or {}).get("effort_matched") or {}
    ab = (res.get("tuning") or {}).get("effort_matched_at_baseline") or {}
    for b, v in em.items():
        lines.append(f"effort-matched vs {b} (tuning runs): at LPV+ULM's activity {matched_cell(v)}; "
                     f"at {b}'s activity (LPV+ULM over alpha) {matched_cell(ab.get(b), 'mae_ulm_at_effort')}")
    return "\n".join(lines)


def headline_markdown(res: dict) -> str:
    """The headline as markdown: one row per baseline (MAE reduction of LPV+ULM with its interval,
    LPV+ULM's effort over the baseline's), then the metric means per controller.

    The cells are those of :func:`table_text` (the same formatters), so the two read alike to
    the last printed digit.

    Parameters
    ----------
    res : dict
        The ``compare.json`` document.

    Returns
    -------
    str
        The two tables, a blank line between them, no trailing newline.
    """
    tuned = (res.get("tuning") or {}).get("chosen") or {}
    axes = ((res.get("tuning") or {}).get("search") or {}).get("axes") or []

    def name(b: str) -> str:
        label = BASELINE_NAMES.get(b, b)
        c = tuned.get(b)
        if not c:
            return label
        more = (f", W_z2 = {c['z2_level']:g}" if "z2_level" in axes else "") + (
            f", region x{c['region_scale']:g}" if "region_scale" in axes else "")
        return label + f", tuned (k = {c['z1_corner']:g}{more})"

    ci = f"{100 * res['confidence']:.0f} %"
    lines = md_table([f"LPV+ULM against ({res['n_runs']} runs)", f"MAE reduction [{ci} CI]",
                      "LPV+ULM's effort over the baseline's"],
                     [[name(b), reduction_cell(res[reduction_key(b)], "mae"), effort_cell(res[reduction_key(b)])]
                      for b in bases(res)])
    names = res["controllers"]
    lines += [""] + md_table(["mean over the runs", *names],
                             [[LABELS[m], *(metric_value(m, res["metrics"][n][m]) for n in names)]
                              for m in ("mae", "pedal_activity", "switches")])
    return "\n".join(lines)


def cycles_markdown(res: dict) -> str:
    """The drive cycles as markdown: per cycle its runs, the metric means per controller and the MAE
    reduction of LPV+ULM against each baseline ("" without cycles).

    Parameters
    ----------
    res : dict
        The ``compare.json`` document.
    """
    if not res.get("cycles"):
        return ""
    names = res["controllers"]
    rows = []
    for cyc, g in res["cycles"].items():
        m = g.get("metrics") or {}
        mae = " / ".join(metric_value("mae", (m.get(n) or {}).get("mae")) for n in names) if m else "n/a"
        act = " / ".join(metric_value("pedal_activity", (m.get(n) or {}).get("pedal_activity"))
                         for n in names) if m else "n/a"
        rows.append([cyc, g["n_runs"], mae, act,
                     *(reduction_cell(g.get(reduction_key(b)), "mae") for b in bases(res))])
    order = " / ".join(names)
    return "\n".join(md_table(["cycle", "runs", f"MAE (m/s): {order}", f"pedal activity (%/s): {order}",
                                *(f"MAE vs {b}" for b in bases(res))], rows))


def tuning_markdown(res: dict) -> str:
    """The tuned baselines as markdown: each baseline's chosen weights, its tuning MAE and pedal activity,
    and the effort-matched reductions ("" without tuning).

    Parameters
    ----------
    res : dict
        The ``compare.json`` document (its ``tuning``).
    """
    tun = res.get("tuning")
    if not tun:
        return ""
    ab = tun.get("effort_matched_at_baseline") or {}
    pos = (tun.get("search") or {}).get("position") or {}
    names = {"z1_corner": "k", "z2_level": "W_z2", "region_scale": "radius"}

    def where(b: str) -> str:
        return ", ".join(f"{names[a]} {w}" for a, w in (pos.get(b) or {}).items()) or "grid only"

    return "\n".join(md_table(
        ["baseline", "W_z1 corner k", "W_z2", "pole-region radius x", "on the searched axes", "tuning MAE (m/s)",
         "tuning pedal activity (%/s)", "reduction at LPV+ULM's activity",
         "reduction at the baseline's activity (LPV+ULM over alpha)"],
        [[b, f"{c['z1_corner']:g}", f"{c['z2_level']:g}", f"{c['region_scale']:g}", where(b),
          f"{c['mae']:.4f}", f"{c['pedal_activity']:.0f}" + ("" if c["cap_met"] else " (cap not met)"),
          matched_cell(tun["effort_matched"].get(b)), matched_cell(ab.get(b), "mae_ulm_at_effort")]
         for b, c in tun["chosen"].items()]))


def report_markdown(sc: Scenario, res: dict, synth_summary: dict, representative: str, plant: str) -> str:
    """``report.md``: the setting, the metric means, the reductions, the drive cycles and the tuned baselines.

    Parameters
    ----------
    sc : Scenario
        The scenario the comparison ran (name, alpha, ULM form and filter, sample time, runs, seed).
    res : dict
        The ``compare.json`` document.
    synth_summary : dict
        Controller -> its synthesis summary (``gamma``); empty for the iP controller.
    representative : str
        The profile of the figures.
    plant : str
        One line naming the truth plant (:func:`ulmlpv.vehicle.scenario.plant_description`).
    """
    names = res["controllers"]
    out = [f"# ulmlpv compare: {sc.name}", "", sc.description or "", ""]
    out += [
        "## Setting",
        "",
        f"- {plant}",
        f"- alpha = {sc.ulm.alpha} m/s^2 per full pedal ({sc.ulm.form} form, G_u {sc.ulm.filter.kind} "
        f"tau {sc.ulm.filter.tau} s), controller sample time {sc.simulation.controller_dt} s",
        f"- {res['n_runs']} runs: {sc.compare.runs} seeded random profiles (root seed {sc.seed}) "
        f"+ {len(sc.simulation.files)} drive-cycle files, each repeated over {max(sc.compare.runs, 1)} noise seeds; "
        "same profile and noise for every controller",
        "",
    ]
    gammas = [synth_summary.get(n, {}).get("gamma") for n in names]
    out += md_table(["controller", "what", "gamma"],
                    [[n, DESCRIPTIONS.get(n, n), f"{g:.4g}" if g is not None else "-"] for n, g in zip(names, gammas)])
    out += ["", "## Metrics (mean over runs)", ""]
    out += md_table(["metric", *names], [[LABELS[m], *(metric_value(m, res["metrics"][n][m]) for n in names)]
                                         for m in METRICS])
    out += ["", f"## Reductions of LPV+ULM ({100 * res['confidence']:.0f} % paired bootstrap CI, "
            f"{res['n_runs']} random-profile runs)", ""]
    out += md_table(["against", "MAE", "RMS", "max", "effort of LPV+ULM / baseline"],
                    [[b, *(reduction_cell(res[reduction_key(b)], m) for m in ("mae", "rms", "max")),
                      effort_cell(res[reduction_key(b)])] for b in bases(res)])
    if res.get("cycles"):
        out += ["", "## Drive cycles (each repeated over noise seeds)", "", cycles_markdown(res)]
    tun = res.get("tuning")
    if tun:
        out += ["", f"## Tuned baselines (tune-baseline: {tun['tuning_runs']} tuning runs, seed {tun['tuning_seed']}, "
                f"pedal cap {tun['pedal_cap']:.1f} %/s = {tun['pedal_cap_source']})", "", tuning_markdown(res)]
    out += ["", "The paper reports a 38 % reduction of the mean tracking error against LPV-only. The reduction "
            "against LPV + nominal feedforward is what the ultra-local model adds beyond plain feedforward.", "",
            f"Figures for a representative run: `figures_{representative}.png`; per-run metrics: `runs.csv`.", ""]
    return "\n".join(out)
