"""SIGINT (Ctrl-C) and SIGTERM: a request to stop and save, or a stop at once, never a traceback.

Two handlers, for the two kinds of moment of a command:

- :func:`stop_at_once` (installed by the ``aerobat`` entry point before anything else, so the
  second of imports at start-up is covered too): the signal raises :class:`Interrupted`, a
  ``KeyboardInterrupt`` that knows its signal, wherever the command is. Temporary files are
  removed as the stack unwinds (:func:`aerobat.io.atomic_output`); the entry point prints one
  line and exits with 128 + the signal.
- :class:`StopRequest` (:func:`stop_signals`, around the work that can stop cleanly: a flight,
  an optimisation): the first signal is recorded, the command finishes the step in hand, saves
  and exits with 128 + the signal; a second one stops at once.

Worker processes must not see either: :func:`blocked` holds both signals back while they are
started (a child inherits the mask), and each worker ignores them before it lets them through
(ignoring a pending signal discards it), as CPython's own resource tracker does.

Light on purpose (the standard library only): the entry point imports it before the rest.
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

#: the signals that ask a command to stop, with how the messages name them
STOP_SIGNALS = {signal.SIGINT: "SIGINT (Ctrl-C)", signal.SIGTERM: "SIGTERM"}


def exit_code(signum: int) -> int:
    """128 + the signal's number, as a shell reports a process the signal ended: 130 for
    SIGINT, 143 for SIGTERM."""
    return 128 + signum


class Interrupted(KeyboardInterrupt):
    """A stop at once by a signal (a ``KeyboardInterrupt``, so every ``except
    KeyboardInterrupt`` treats SIGTERM as Ctrl-C); ``signum`` is the signal."""

    def __init__(self, signum: int, message: str = ""):
        super().__init__(message or f"interrupted by {STOP_SIGNALS.get(signum, signum)}")
        self.signum = signum


def _raise_interrupted(signum: int, frame) -> None:
    raise Interrupted(signum)


def stop_at_once() -> None:
    """SIGINT and SIGTERM raise :class:`Interrupted` from now on (in the main thread)."""
    for s in STOP_SIGNALS:
        signal.signal(s, _raise_interrupted)


class StopRequest:
    """SIGINT (Ctrl-C) and SIGTERM, turned into a request to stop and save.

    The first signal is recorded: :meth:`reason` (the library's ``should_stop`` callback) then
    names it, and the command finishes the step in hand (a piece of a flight, a generation),
    saves what it computed and exits with :attr:`exit_code`. A second signal stops at once
    (:class:`Interrupted`): what was not saved by then is lost, the temporary files are not.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    def handle(self, signum: int, frame) -> None:
        if self.signum is not None:
            raise Interrupted(signum, f"stopped at once by a second signal, {STOP_SIGNALS[signum]}")
        self.signum = signum

    def reason(self) -> str | None:
        """``"interrupted by SIGINT (Ctrl-C)"`` once a signal came, else None."""
        return None if self.signum is None else f"interrupted by {STOP_SIGNALS[self.signum]}"

    @property
    def exit_code(self) -> int:
        """128 + the signal's number (130 for SIGINT, 143 for SIGTERM)."""
        return exit_code(self.signum or signal.SIGINT)


@contextmanager
def stop_signals() -> Iterator[StopRequest]:
    """Handle SIGINT and SIGTERM with a :class:`StopRequest` inside the block."""
    stop = StopRequest()
    previous = {s: signal.signal(s, stop.handle) for s in STOP_SIGNALS}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


@contextmanager
def blocked() -> Iterator[None]:
    """SIGINT and SIGTERM held back (pending, not lost) in this thread inside the block: the
    processes and threads started here inherit the mask, so none of them can be stopped by
    one before it has decided how to handle it (:func:`leave_to_the_parent`)."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, set(STOP_SIGNALS))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def leave_to_the_parent() -> None:
    """In a worker process: ignore SIGINT and SIGTERM (also when sent to the whole process
    group: the parent decides), then let them through. Ignoring discards one that came while
    they were held back (:func:`blocked`) during the worker's start-up."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, set(STOP_SIGNALS))
