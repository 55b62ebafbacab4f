"""Command-line interface (``ulmlpv``, also ``python -m ulmlpv``): the typer app in
:mod:`ulmlpv.cli.app` and its entry point :func:`main`."""


def _interrupted_early(signum, frame) -> None:
    """SIGINT/SIGTERM before a command has installed its own handler: say so and exit 130/143
    (typer would turn the KeyboardInterrupt into a silent exit 130)."""
    import json
    import os
    import signal
    import sys

    code = 130 if signum == signal.SIGINT else 143
    print("error: interrupted", file=sys.stderr, flush=True)
    argv = sys.argv[1:]
    if "--format=json" in argv or any(a == "--format" and b == "json" for a, b in zip(argv, argv[1:])):
        print(json.dumps({"status": "error", "exit_code": code, "error": "interrupted"}), flush=True)
    os._exit(code)


def main() -> None:
    """The console entry point: install the early interrupt handler, then run the typer app."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupted_early)
    from ulmlpv.cli.app import main as _main

    _main()
