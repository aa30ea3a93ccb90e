"""Holding Ctrl-C and SIGTERM back while one epoch's records are written.

An interrupt raises KeyboardInterrupt wherever the main thread is; landing
between the MCAP messages of an epoch and its row in epochs.csv it would
leave the two files disagreeing about which epochs finished. Inside
:func:`deferred_interrupts` a SIGINT or SIGTERM is remembered instead and
raised as KeyboardInterrupt when the block ends (a few milliseconds later).
"""

from __future__ import annotations

import contextlib
import signal
import threading

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def deferred_interrupts():
    """Hold SIGINT and SIGTERM back for the length of a ``with`` block.

    Yields
    ------
    None
        Inside the block a signal is remembered, not acted on; the handlers
        from before are restored when it ends.

    Raises
    ------
    KeyboardInterrupt
        When the block ends, if a signal arrived during it.

    Notes
    -----
    Off the main thread it does nothing: signals reach only the main thread's
    handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield  # signals only reach the main thread's handlers
        return
    received: list[int] = []
    before = {s: signal.getsignal(s) for s in _SIGNALS}
    for s in _SIGNALS:
        signal.signal(s, lambda signum, frame: received.append(signum))
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
    if received:
        raise KeyboardInterrupt(f"signal {received[0]} while writing an epoch's records")
