"""The tunings' renderings: ``tune-alpha``'s evaluations and choice, ``tune-baseline``'s grid and choices.

Each takes the stage's plain summary (``tune.json``, ``tune_baseline.json``) and returns text.
"""

from __future__ import annotations

from ulmlpv.report.format import md_table


def _J(r: dict) -> str:
    """An evaluation's cost J ("inf" for a diverged or failed one)."""
    return "inf" if r["J"] is None else f"{r['J']:.5g}"


def tune_alpha_text(s: dict) -> str:
    """The evaluated alphas (J, MAE, note) and the choice, as fixed-width text.

    Parameters
    ----------
    s : dict
        The tune-alpha summary (``evaluations``, ``chosen_alpha``, ``J_chosen``, ``next``).
    """
    if "chosen_filter_T" in s:
        return "\n".join(_surface_rows(s) + [
            f"chosen: alpha {s['chosen_alpha']:.4g}, {s['filter_parameter']} = {s['chosen_filter_T']:.4g} s "
            f"(J = {s['J_chosen']:.5g}); next: {s['next']}"])
    rows = [f"{'alpha':>8} {'J':>10} {'MAE m/s':>9}  note"]
    for r in s["evaluations"]:
        mae = "-" if r["mae"] is None else f"{r['mae']:.4f}"
        rows.append(f"{r['alpha']:>8.4g} {_J(r):>10} {mae:>9}  {r.get('note', '')}")
    rows.append(f"chosen alpha: {s['chosen_alpha']:.4g} (J = {s['J_chosen']:.5g}); next: {s['next']}")
    return "\n".join(rows)


def _surface(s: dict) -> tuple[list, list, dict]:
    """alphas, T_i values and (alpha, T_i) -> evaluation of an (alpha, T_i) grid summary."""
    ev = {(r["alpha"], r["T_i"]): r for r in s["evaluations"]}
    return sorted({a for a, _ in ev}), sorted({T for _, T in ev}), ev


def _cell(r: dict | None) -> str:
    """J (MAE) of one grid point; "-" where it was not evaluated."""
    if r is None:
        return "-"
    return _J(r) + ("" if r["mae"] is None else f" ({r['mae']:.4f})")


def _surface_rows(s: dict) -> list[str]:
    """The (alpha, T_i) grid as fixed-width text: J (MAE m/s) with alpha down and T_i across."""
    alphas, Ts, ev = _surface(s)
    rows = [f"J (MAE m/s) over alpha and {s['filter_parameter']} (s)",
            f"{'alpha':>8} " + "".join(f"{T:>20g}" for T in Ts)]
    for a in alphas:
        rows.append(f"{a:>8.4g} " + "".join(f"{_cell(ev.get((a, T))):>20}" for T in Ts))
    return rows


def tune_alpha_markdown(s: dict) -> str:
    """The evaluated alphas and the choice, as a markdown table.

    Parameters
    ----------
    s : dict
        The tune-alpha summary.
    """
    if "chosen_filter_T" in s:
        alphas, Ts, ev = _surface(s)
        md = md_table(["alpha", *(f"{s['filter_parameter']} = {T:g} s: J (MAE m/s)" for T in Ts)],
                      [[f"{a:.4g}", *(_cell(ev.get((a, T))) for T in Ts)] for a in alphas])
        return "\n".join(md) + (f"\n\nchosen: alpha **{s['chosen_alpha']:.4g}**, {s['filter_parameter']} = "
                                f"**{s['chosen_filter_T']:.4g} s**")
    md = md_table(["alpha", "J", "MAE (m/s)", "note"],
                  [[f"{r['alpha']:.4g}", _J(r), "-" if r["mae"] is None else format(r["mae"], ".4f"),
                    r.get("note", "")] for r in s["evaluations"]])
    return "\n".join(md) + f"\n\nchosen alpha: **{s['chosen_alpha']:.4g}**"


def _varied(s: dict) -> list[tuple[str, str]]:
    """The point coordinates a grid table shows: k and W_z2 always, the region scale when searched."""
    cols = [("z1_corner", "k"), ("z2_level", "W_z2")]
    if "region_scale" in (s.get("search") or {}).get("axes", []):
        cols.append(("region_scale", "region x"))
    return cols


def _search_line(s: dict) -> str | None:
    """How the search went: the axes searched and fixed, its rounds and points, where each choice lies."""
    se = s.get("search")
    if not se:
        return None
    fixed = ", ".join(f"{a} {v:g}" for a, v in se["fixed"].items())
    where = "; ".join(f"{c}: " + ", ".join(f"{a} {w}" for a, w in pos.items()) for c, pos in se["position"].items()
                      if pos)
    if not se["rounds_max"]:
        return f"grid only (search_rounds: 0), {se['coarse_points']} points" + (f"; {where}" if where else "")
    return (f"search over {', '.join(se['axes']) or 'no axis'} (fixed: {fixed or 'none'}; resolution x"
            f"{se['resolution']:g}): {se['coarse_points']} coarse points, {se['points'] - se['coarse_points']} added "
            f"in {se['rounds']} of at most {se['rounds_max']} rounds" + ("" if se["converged"] else ", NOT converged")
            + (f"; {where}" if where else ""))


def _choice_lines(s: dict) -> list[str]:
    """The pedal cap, the search and the choice per baseline, one line each."""
    rows = [f"pedal cap {s['pedal_cap']:.1f} %/s ({s['pedal_cap_source']}); {s['tuning_runs']} tuning runs, "
            f"seed {s['tuning_seed']}"]
    if (line := _search_line(s)) is not None:
        rows.append(line)
    for c, v in s["chosen"].items():
        region = "" if v["region_scale"] == 1.0 else f", region x{v['region_scale']:g}"
        rows.append(f"chosen for {c}: k = {v['z1_corner']:g}, W_z2 = {v['z2_level']:g}{region} (MAE {v['mae']:.4f}, "
                    f"PA {v['pedal_activity']:.0f} %/s{'' if v['cap_met'] else ', NO point met the cap'})")
    return rows


def tune_baseline_text(s: dict) -> str:
    """The tuning points (MAE and pedal activity per baseline), LPV+ULM over alpha, the search and the choices.

    Parameters
    ----------
    s : dict
        The tune-baseline summary (``points``, ``lpv_ulm``, ``chosen``, ``pedal_cap``, ``search``, ...).
    """
    ctrl = list(s["chosen"])
    cols = _varied(s)
    rows = ["".join(f"{h:>9}" for _, h in cols) + " " + "".join(f"{c + ' MAE':>14}{'PA %/s':>8}" for c in ctrl)]
    for p in s["points"]:
        cells = "".join(f"{p[c]['mae']:>14.4f}{p[c]['pedal_activity']:>8.0f}" if p[c]["ok"] else f"{'failed':>22}"
                        for c in ctrl)
        rows.append("".join(f"{p[k]:>9g}" for k, _ in cols) + " " + cells)
    rows.append("")
    for r in s["lpv_ulm"]:
        rows.append(f"lpv_ulm alpha {r['alpha']:g}: " + (f"MAE {r['mae']:.4f}, PA {r['pedal_activity']:.0f} %/s"
                                                         if r["ok"] else f"failed ({r.get('note')})"))
    return "\n".join(rows + _choice_lines(s))


def tune_baseline_markdown(s: dict) -> str:
    """The tuning points as a markdown table, then the cap, the search and the choices.

    Parameters
    ----------
    s : dict
        The tune-baseline summary.
    """
    ctrl = list(s["chosen"])
    cols = _varied(s)
    md = md_table([h for _, h in cols] + [f"{c} MAE (m/s) / PA (%/s)" for c in ctrl],
                  [[f"{p[k]:g}" for k, _ in cols]
                   + [f"{p[c]['mae']:.4f} / {p[c]['pedal_activity']:.0f}" if p[c]["ok"] else "failed" for c in ctrl]
                   for p in s["points"]])
    return "\n".join(md) + "\n\n" + "\n".join(_choice_lines(s))
