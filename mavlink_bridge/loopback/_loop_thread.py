"""The one background thread of a loopback service (the autopilot, the relay).

Both run a socket loop on a daemon thread until told to stop, refuse a second `start`, stop
idempotently, and keep the exception that ended the loop for their owner to report.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

__all__ = ["LoopThread"]


class LoopThread:
    """Runs ``body()`` on one daemon thread; `body` loops until `stopping` is set.

    Parameters
    ----------
    owner : str
        Named in the error of a second `start` (``"FaultyRelay already started"``).
    """

    def __init__(self, owner: str) -> None:
        self._owner = owner
        self._thread: threading.Thread | None = None
        self.stopping = threading.Event()
        self.error: BaseException | None = None  # what ended `body`, None while healthy

    @property
    def started(self) -> bool:
        """Whether `start` ran and `stop` has not."""
        return self._thread is not None

    @property
    def alive(self) -> bool:
        """Whether the thread runs now (started, not stopped, and `body` has not ended)."""
        return self._thread is not None and self._thread.is_alive()

    def start(self, body: Callable[[], None], *, name: str, ready_timeout_s: float = 5.0) -> None:
        """Start `body` on a new thread called `name`; returns once the thread runs."""
        if self._thread is not None:
            raise RuntimeError(f"{self._owner} already started")
        self.stopping.clear()
        self.error = None
        running = threading.Event()

        def main() -> None:
            running.set()
            try:
                body()
            except Exception as exc:  # the thread must not die silently: keep it for the owner
                self.error = exc
                raise

        self._thread = threading.Thread(target=main, name=name, daemon=True)
        self._thread.start()
        running.wait(ready_timeout_s)

    def stop(self, timeout_s: float = 5.0) -> None:
        """Ask `body` to end and wait for the thread (idempotent)."""
        self.stopping.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
