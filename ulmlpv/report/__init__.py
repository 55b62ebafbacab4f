"""Renderings of plain results: text and markdown tables, rich tables, and the figures.

============== ==============================================================
fields         the result documents' field names (metrics, reduction keys)
format         cells (reductions, intervals, effort) and the markdown table writer
compare        the comparison's terminal table, rich table and ``report.md``
robustness     the robustness table
tuning         tune-alpha and tune-baseline tables
stages         identify, synth and simulate tables; the CLI's stage and column listings
rich           a table given as data, printed with rich on a terminal
figures        design plots, paper Figs. 2 and 5-8, event zooms, the Pareto picture (PNG)
============== ==============================================================

Everything here takes dicts, scenario objects or design results and never imports
:mod:`ulmlpv.experiments` (the layer above it).
"""
