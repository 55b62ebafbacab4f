"""The renderings of the single stages and of the CLI's listings: identify, synth, simulate, stage tables, columns.

Each takes a stage's plain summary (or the CLI's rows) and returns text or markdown.
"""

from __future__ import annotations

from ulmlpv.report.format import md_table


def identify_lines(s: dict, nominal_file: str) -> list[str]:
    """The identified nominal model, one fact a line.

    Parameters
    ----------
    s : dict
        The identify stage's summary (``mass_kg``, ``T_s``, ``b_range``, ``meta``).
    nominal_file : str
        Where the nominal file is.
    """
    meta = s.get("meta", {})
    return [f"plant      {meta.get('vehicle')}  ({meta.get('bench')})",
            f"mass       {s['mass_kg']:.1f} kg",
            f"lag T      {s['T_s']:.4g} s  (throttle {meta.get('T_throttle')}, brake {meta.get('T_brake')})",
            f"gain box b [{s['b_range'][0]:.4g}, {s['b_range'][1]:.4g}] N/%",
            f"bench      {meta.get('test_points')} points, settle {meta.get('settle_s'):.3g} s, "
            f"average {meta.get('average_s'):.3g} s",
            f"nominal    {nominal_file}"]


def identify_text(s: dict, nominal_file: str) -> str:
    """The identified nominal model as text.

    Parameters
    ----------
    s : dict
        The identify stage's summary.
    nominal_file : str
        Where the nominal file is.
    """
    return "\n".join(identify_lines(s, nominal_file))


def identify_markdown(s: dict, nominal_file: str) -> str:
    """The identified nominal model as a markdown code block.

    Parameters
    ----------
    s : dict
        The identify stage's summary.
    nominal_file : str
        Where the nominal file is.
    """
    return "\n".join(f"    {x}" for x in identify_lines(s, nominal_file))


def synth_text(summary: dict, paths: dict) -> str:
    """The designs (gamma, vertices, verified, synthesis step) and their folders as text.

    Parameters
    ----------
    summary : dict
        Design name -> its synthesis summary.
    paths : dict
        Design name -> its synthesis folder.
    """
    rows = [f"{'controller':<10} {'gamma':>9} {'vertices':>8} {'verified':>8}  step"]
    for name, r in summary.items():
        rows.append(f"{name:<10} {r['gamma']:>9.4g} {r['vertices']:>8} {str(r['verified']):>8}  {r.get('step')}")
    return "\n".join(rows) + "\n" + "\n".join(f"artefacts {n}: {p}" for n, p in paths.items())


def synth_markdown(summary: dict) -> str:
    """The designs as a markdown table.

    Parameters
    ----------
    summary : dict
        Design name -> its synthesis summary.
    """
    return "\n".join(md_table(["controller", "gamma", "vertices", "verified", "step"],
                              [[n, f"{r['gamma']:.4g}", r["vertices"], r["verified"], r.get("step")]
                               for n, r in summary.items()]))


def simulate_text(runs: list[dict], folder: str) -> str:
    """Each run's MAE, max error and time outside the band as text, then the artefacts folder.

    Parameters
    ----------
    runs : list of dict
        The run summaries.
    folder : str
        The simulate stage's folder.
    """
    rows = [f"{'controller':<9} {'profile':<14} {'MAE m/s':>8} {'max m/s':>8} {'outside band':>12}"]
    for r in runs:
        rows.append(f"{r['controller']:<9} {r['profile']:<14} {r['mae']:>8.4f} {r['max']:>8.3f} "
                    f"{100 * r['outside_band']:>11.2f}%")
    return "\n".join(rows) + f"\nartefacts: {folder}"


def simulate_markdown(runs: list[dict]) -> str:
    """Each run's MAE, max error and time outside the band as a markdown table.

    Parameters
    ----------
    runs : list of dict
        The run summaries.
    """
    return "\n".join(md_table(["controller", "profile", "MAE (m/s)", "max (m/s)", "outside band"],
                              [[r["controller"], r["profile"], f"{r['mae']:.4f}", f"{r['max']:.3f}",
                                f"{100 * r['outside_band']:.2f} %"] for r in runs]))


def _hit(s: dict) -> str:
    return "hit" if s["cache_hit"] else "miss"


def stages_text(stages: list[dict]) -> str:
    """The stages of a command (cache hit or miss, seconds, folder) as text.

    Parameters
    ----------
    stages : list of dict
        :meth:`ulmlpv.experiments.runs.StageOutcome.as_json` of each stage.
    """
    rows = [f"{'stage':<12} {'cache':<6} {'seconds':>8}  path"]
    for s in stages:
        rows.append(f"{s['stage']:<12} {_hit(s):<6} {s['seconds']:>8.2f}  {s['path']}")
    return "\n".join(rows)


def stages_markdown(stages: list[dict]) -> str:
    """The stages of a command as a markdown table.

    Parameters
    ----------
    stages : list of dict
        :meth:`ulmlpv.experiments.runs.StageOutcome.as_json` of each stage.
    """
    return "\n".join(md_table(["stage", "cache", "seconds", "path"],
                              [[s["stage"], _hit(s), f"{s['seconds']:.2f}", f"`{s['path']}`"] for s in stages]))


def columns(header: list[str], rows: list[list]) -> str:
    """A plain-text table: every column as wide as its widest cell; numbers right-aligned.

    Parameters
    ----------
    header : list of str
        Column titles.
    rows : list of lists
        The cells; a column whose cells are all numbers is right-aligned.
    """
    cells = [header] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    numeric = [bool(rows) and all(isinstance(r[i], (int, float)) for r in rows) for i in range(len(header))]
    return "\n".join("  ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in zip(r, widths, numeric)).rstrip()
                     for r in cells)


def export_lines(s: dict, folder) -> list[str]:
    """The exported controller FMU and its check, one fact per line.

    Parameters
    ----------
    s : dict
        The export-fmu stage's summary.
    folder : path
        Its cache folder.
    """
    lines = [f"{s['controller']}: {s['fmu']} (FMI 2.0 co-simulation, model identifier {s['model_identifier']}, "
             f"one sample per {s['h']:g} s step, {s['n_parameters']} parameters)"]
    if s["compiled"]:
        lines.append(f"binary: linux64, {s['compiler']} {' '.join(s['compile_flags'])}")
    else:
        lines.append("binary: none (no C compiler found): sources only, compile them in the importing tool")
    c = s.get("check")
    if c is None:
        lines.append("check: not run (no binary)")
    else:
        worst = max(c["max_abs_difference"].values(), default=0.0)
        verdict = "bit-identical" if c["bit_identical"] else f"within {worst:.2g} (not bit for bit)"
        lines.append(f"check: {verdict} to the in-process controller over {c['samples']} samples of a recorded "
                     f"closed-loop run ({c['profile']}), every output")
    lines.append(f"folder: {folder}")
    return lines


def export_text(s: dict, folder) -> str:
    """The exported FMU as text (:func:`export_lines`).

    Parameters
    ----------
    s : dict
        The export-fmu stage's summary.
    folder : path
        Its cache folder.
    """
    return "\n".join(export_lines(s, folder))


def export_markdown(s: dict, folder) -> str:
    """The exported FMU as a markdown code block (:func:`export_lines`).

    Parameters
    ----------
    s : dict
        The export-fmu stage's summary.
    folder : path
        Its cache folder.
    """
    return "\n".join(f"    {x}" for x in export_lines(s, folder))
