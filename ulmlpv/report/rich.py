"""Tables on a terminal: the rich rendering of a table given as data (``{title, columns, rows, footer}``)."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table


def print_rich(table: dict) -> None:
    """Print a rich table on the terminal, then its footer lines.

    Parameters
    ----------
    table : dict
        ``title`` (str), ``columns`` (list of str; the first left-aligned, the others right),
        ``rows`` (list of lists of cells) and ``footer`` (list of str, optional).
    """
    t = Table(title=table.get("title"))
    for i, c in enumerate(table["columns"]):
        t.add_column(c, justify="left" if i == 0 else "right")
    for row in table["rows"]:
        t.add_row(*[str(x) for x in row])
    console = Console()
    console.print(t)
    for line in table.get("footer", []):
        console.print(line)
