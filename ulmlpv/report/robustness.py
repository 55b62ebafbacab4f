"""The robustness table of ``compare --robustness`` (``robustness.md``, and appended to the comparison's output)."""

from __future__ import annotations

from ulmlpv.report.fields import reduction_key
from ulmlpv.report.format import md_table, metric_value, reduction_cell


def _mae_cell(m: dict) -> str:
    """A controller's MAE in one case, flagged with its diverged or oscillating run count."""
    v = m["mae"]
    flag = (f" (div. {m['diverged_runs']:d})" if m["diverged_runs"] else
            f" (osc. {m['oscillating_runs']:d})" if m["oscillating_runs"] else "")
    return ("-" if v is None else f"{v:.4f}") + flag


def robustness_markdown(res: dict) -> str:
    """Every controller's MAE and pedal activity, and LPV+ULM's MAE reductions, per case.

    Parameters
    ----------
    res : dict
        The ``robustness.json`` document (``controllers``, ``runs_per_case``, ``seed``,
        ``case_order``, ``cases``).
    """
    names = res["controllers"]
    base_names = names[1:]
    title = (f"## Robustness: truth plant changed, nominal model and controllers fixed ({res['runs_per_case']} runs "
             f"per case, seed {res['seed']})")
    rows = []
    for cname in res.get("case_order") or res["cases"]:
        c = res["cases"][cname]
        rows.append([cname, c["what"], *(_mae_cell(c["metrics"][n]) for n in names),
                     " / ".join(metric_value("pedal_activity", c["metrics"][n].get("pedal_activity"))
                                for n in names),
                     *(reduction_cell(c.get(reduction_key(b)), "mae") for b in base_names)])
    header = ["case", "what", *(f"MAE {n}" for n in names), "pedal activity (%/s): " + " / ".join(names),
              *(f"vs {b}" for b in base_names)]
    return "\n".join([title, "", *md_table(header, rows)])
