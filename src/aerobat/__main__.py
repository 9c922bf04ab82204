"""``python -m aerobat`` and the ``aerobat`` script: the command line.

SIGINT (Ctrl-C) and SIGTERM are handled from the first moment: the handlers are set before the
command line is imported (numpy, numba, typer and the library take about a second), so a signal
during start-up is one line and exit 130/143, not a traceback (:mod:`aerobat.signals`). Only
the import of the ``aerobat`` package itself (a few standard-library modules) comes before.
"""


def main() -> None:
    from aerobat import signals

    signals.stop_at_once()
    try:
        from aerobat.cli import main as run
    except BaseException as err:  # a signal during the imports, maybe inside compiled code
        interrupt = err
        while interrupt is not None and not isinstance(interrupt, KeyboardInterrupt):
            interrupt = interrupt.__cause__ or interrupt.__context__
        if interrupt is None:
            raise
        import sys

        signum = getattr(interrupt, "signum", signals.signal.SIGINT)
        why = str(interrupt) or f"interrupted by {signals.STOP_SIGNALS[signum]}"
        print(f"interrupted: {why}, while starting; nothing was done", file=sys.stderr)
        raise SystemExit(signals.exit_code(signum)) from None
    run()


if __name__ == "__main__":
    main()
