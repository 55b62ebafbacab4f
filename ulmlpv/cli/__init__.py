"""Command-line interface (``ulmlpv``, also ``python -m ulmlpv``)."""


def main() -> None:
    from ulmlpv.cli.app import main as _main

    _main()
