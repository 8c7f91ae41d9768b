"""Process mode shared by ``python -m mavlink_bridge.loopback`` and ``... .relay``."""

from __future__ import annotations

import signal
import sys
import threading

__all__ = ["run_until_signalled"]


def run_until_signalled(service, banner: str) -> int:
    """Run `service` (a context manager with an ``error`` attribute) until SIGINT / SIGTERM.

    Prints `banner` once it is up (tests and scripts wait for that line). Returns 0 on a
    signal, 1 if the service's thread stopped with an error.
    """
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    with service:
        sys.stdout.write(banner.format(service=service) + "\n")
        sys.stdout.flush()
        while not stop.wait(0.5):
            if service.error is not None:
                return 1
    return 0
