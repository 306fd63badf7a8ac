"""Ctrl-C and kill safety for training runs: the first SIGINT or SIGTERM asks the run to stop at
its next safe point (files written, best model kept); a second one aborts at once."""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from types import FrameType
from typing import Any


@contextlib.contextmanager
def stop_on_signals(target: Any, unit: str) -> Iterator[None]:
    """While the block runs, SIGINT and SIGTERM set ``target.stop_requested = True`` and print
    that the run stops after this ``unit`` (``"step"``, ``"iteration"``); a second signal
    raises ``KeyboardInterrupt``. The previous handlers are restored on exit.

    Args:
        target: the object the training loop polls (a callback, a trainer).
        unit: what the run finishes before it stops, for the message.
    """
    count = 0

    def handler(signum: int, frame: FrameType | None) -> None:
        nonlocal count
        count += 1
        target.stop_requested = True
        if count > 1:
            raise KeyboardInterrupt
        print(f"\nacas-marl train: {signal.Signals(signum).name}: stopping after this {unit} "
              "(again to abort)", file=sys.stderr)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
