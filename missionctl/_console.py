"""What ``missionctl`` tells the operator while it works: notices, progress, foreign prints.

Everything here writes to stderr; stdout carries only the result (the summary or one JSON
object), so ``missionctl plan ... --json | jq`` always gets JSON.

- `Console`: the verbosity (``-q`` / ``-v``) and the streams.
- `Progress`: items done of a transfer; redrawn in place on a terminal, one line every
  `Progress.period_s` otherwise (a log file or a CI job sees a 70 s upload move).
- `StageProgress`: the stages of planning (load, inflate, plan, ...); silent while each is
  quick, then "still inflating, 12 s" - live on a terminal, periodic lines otherwise.
- `ForeignOutput`: stdout while library code runs; pymavlink prints its own messages there
  ("EOF on TCP socket"). They go to stderr with ``-v``, are dropped otherwise, and are
  bounded either way.
- `compile_notice`: one line when numba compiles on first use (else up to a minute of silence).
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import TextIO

QUIET, NORMAL, VERBOSE = -1, 0, 1


def _is_tty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class Console:
    """The streams and the verbosity of one ``missionctl`` run.

    Parameters
    ----------
    verbosity : int
        `QUIET` (``-q``: errors and the result only), `NORMAL`, `VERBOSE` (``-v``).
    out, err : text streams
        Default ``sys.stdout`` / ``sys.stderr`` at construction.
    """

    def __init__(self, verbosity: int = NORMAL, *, out: TextIO | None = None,
                 err: TextIO | None = None, clock: Callable[[], float] = time.monotonic):
        self.verbosity = verbosity
        self.out = out if out is not None else sys.stdout
        self.err = err if err is not None else sys.stderr
        self.clock = clock

    def notice(self, text: str) -> None:
        """A line on stderr unless ``-q``."""
        if self.verbosity >= NORMAL:
            self.err.write(text + "\n")
            self.err.flush()

    def detail(self, text: str) -> None:
        """A line on stderr with ``-v`` only."""
        if self.verbosity >= VERBOSE:
            self.err.write(text + "\n")
            self.err.flush()

    def progress(self, label: str) -> Progress:
        return Progress(label, self.err, clock=self.clock, enabled=self.verbosity >= NORMAL)

    def stages(self, label: str) -> StageProgress:
        return StageProgress(label, self.err, clock=self.clock,
                             enabled=self.verbosity >= NORMAL,
                             verbose=self.verbosity >= VERBOSE)

    @contextlib.contextmanager
    def foreign_output(self) -> Iterator[ForeignOutput]:
        """Redirect ``sys.stdout`` while library code runs (see `ForeignOutput`)."""
        foreign = ForeignOutput(self.err if self.verbosity >= VERBOSE else None)
        previous = sys.stdout
        sys.stdout = foreign
        try:
            yield foreign
        finally:
            sys.stdout = previous
            foreign.close()


class ForeignOutput:
    """A stand-in for stdout: whole lines go to `stream` as ``pymavlink: ...``, at most
    `limit` of them (then one line saying how many more were dropped); None drops all."""

    def __init__(self, stream: TextIO | None, *, limit: int = 20, prefix: str = "pymavlink: "):
        self.stream = stream
        self.limit = limit
        self.prefix = prefix
        self.lines = 0
        self._partial = ""
        self._lock = threading.Lock()

    def write(self, text: str) -> int:
        with self._lock:
            self._partial += text
            *whole, self._partial = self._partial.split("\n")
            for line in whole:
                self._emit(line)
        return len(text)

    def _emit(self, line: str) -> None:
        self.lines += 1
        if self.stream is not None and self.lines <= self.limit:
            self.stream.write(f"{self.prefix}{line}\n")

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()

    def isatty(self) -> bool:
        return False

    def close(self) -> None:
        with self._lock:
            if self._partial:
                self._emit(self._partial)
                self._partial = ""
            if self.stream is not None and self.lines > self.limit:
                self.stream.write(f"{self.prefix}... {self.lines - self.limit} more lines "
                                  "not shown\n")
                self.stream.flush()


class Progress:
    """Items done, as ``callback(done, total)`` from a transfer; `close` ends the display.

    The client reports ``(done, total)`` per transfer (mission, fence, rally); a new transfer
    (another total, or done going back) is banked so the sum only ever moves forward. On a
    terminal the bar is redrawn in place (at most 10 times a second); otherwise one line is
    written every `period_s` while items keep arriving, and a last one at `close`.
    """

    period_s = 5.0
    redraw_s = 0.1

    def __init__(self, label: str, stream: TextIO | None = None, *,
                 clock: Callable[[], float] = time.monotonic, enabled: bool = True,
                 tty: bool | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _is_tty(self.stream) if tty is None else tty
        self.clock = clock
        self.enabled = enabled
        self.finished = (0, 0)  # done / total of the transfers already over
        self.current = (0, 0)
        self.calls = 0
        self._started = clock()
        self._last_write: float | None = None
        self._line_open = False  # a bar drawn on the terminal, not yet ended by a newline

    def __call__(self, done: int, total: int) -> None:
        self.calls += 1
        if self.calls == 1:
            self._started = self.clock()  # the transfer began (connecting is not counted)
        if total != self.current[1] or done < self.current[0]:
            # A new transfer began: bank the previous one.
            self.finished = (
                self.finished[0] + self.current[0], self.finished[1] + self.current[1]
            )
        self.current = (done, total)
        if not self.enabled:
            return
        now = self.clock()
        if self.tty:
            done_all, total_all = self._totals()
            if 0 < total_all == done_all:
                # Complete: end the line now, so the next bar (the readback after the
                # upload) starts on a line of its own instead of overwriting this one.
                self._last_write = now
                self.stream.write(f"\r{self._bar()}\n")
                self.stream.flush()
                self._line_open = False
            elif self._last_write is None or now - self._last_write >= self.redraw_s:
                self._last_write = now
                self.stream.write(f"\r{self._bar()}")
                self.stream.flush()
                self._line_open = True
        elif now - (self._last_write if self._last_write is not None else self._started) >= (
                self.period_s):
            self._last_write = now
            self.stream.write(f"{self._line()}\n")
            self.stream.flush()

    def _totals(self) -> tuple[int, int]:
        return (self.finished[0] + self.current[0], self.finished[1] + self.current[1])

    def _bar(self) -> str:
        done_all, total_all = self._totals()
        width = 30
        filled = width if total_all <= 0 else round(width * done_all / total_all)
        bar = "#" * filled + "." * (width - filled)
        return f"{self.label} [{bar}] {done_all}/{total_all}"

    def _line(self) -> str:
        done, total = self._totals()
        return f"{self.label}: {done}/{total} items, {self.clock() - self._started:.0f} s"

    def close(self, *, completed: bool = True) -> None:
        """End the display: the final count; after a failure only the end of the terminal
        line (the error line that follows says what happened)."""
        if not self.calls or not self.enabled:
            return
        if self.tty:
            if self._line_open:
                self.stream.write(f"\r{self._bar()}\n" if completed else "\n")
                self._line_open = False
        elif completed:
            self.stream.write(f"{self._line()}\n")
        self.stream.flush()
        self.calls = 0

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type, *exc) -> None:
        self.close(completed=exc_type is None)


_STAGE_WORDS = {
    "load": "loading the map",
    "inflate": "inflating obstacles",
    "plan": "searching routes",
    "build": "building the mission",
    "write": "writing files",
    "figure": "drawing the figure",
}


class StageProgress:
    """Planning stages as ``callback(stage)``; `tick` reports the one running, if slow.

    A stage that ends within `quiet_s` is never mentioned (small maps stay silent). A longer
    one is shown: on a terminal as one line redrawn every `redraw_s` ("plan: inflating
    obstacles, 42 %, 3 s"), otherwise as a line when it passes `quiet_s` and again every
    `period_s`. The percentage is the running stage's completed fraction, as last reported
    through `fraction` (the planner reports it about every 0.25 s from its sliced kernels,
    see `planner._progress`); a stage that reports none shows the elapsed time only.
    `start` runs `tick` from a daemon thread; `close` stops it. With `verbose`, each stage's
    start is a line of its own.
    """

    quiet_s = 2.0
    period_s = 5.0
    redraw_s = 0.25

    def __init__(self, label: str, stream: TextIO | None = None, *,
                 clock: Callable[[], float] = time.monotonic, enabled: bool = True,
                 verbose: bool = False, tty: bool | None = None) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.tty = _is_tty(self.stream) if tty is None else tty
        self.clock = clock
        self.enabled = enabled
        self.verbose = verbose
        self.stage: str | None = None
        self.done: float | None = None
        self._since = clock()
        self._last_line: float | None = None
        self._drawn = False
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, stage: str) -> None:
        with self._lock:
            self._end_line()
            self.stage = stage
            self.done = None
            self._since = self.clock()
            self._last_line = None
            if self.enabled and self.verbose:
                self.stream.write(f"{self.label}: {_STAGE_WORDS.get(stage, stage)}\n")
                self.stream.flush()

    def fraction(self, done: float) -> None:
        """The running stage's completed fraction (0..1), from the planning thread; shown at
        once if the display is due (`tick`), else by the next tick."""
        self.done = min(max(float(done), 0.0), 1.0)
        self.tick()

    def tick(self) -> None:
        with self._lock:
            if not self.enabled or self.stage is None:
                return
            now = self.clock()
            running = now - self._since
            if running < self.quiet_s:
                return
            words = _STAGE_WORDS.get(self.stage, self.stage)
            done = self.done
            share = "" if done is None else f"{100.0 * done:.0f} %, "
            text = f"{self.label}: {words}, {share}{running:.0f} s"
            if self.tty:
                self.stream.write(f"\r{text}\033[K")
                self._drawn = True
            elif self._last_line is None or now - self._last_line >= self.period_s:
                self._last_line = now
                self.stream.write(f"{text}\n")
            else:
                return
            self.stream.flush()

    def _end_line(self) -> None:
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def start(self) -> StageProgress:
        if not self.enabled or self._thread is not None:
            return self
        interval = self.redraw_s if self.tty else 0.5

        def run() -> None:
            while not self._stop.wait(interval):
                self.tick()

        self._thread = threading.Thread(target=run, name="missionctl-progress", daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        with self._lock:
            self._end_line()
            self.stage = None


@contextlib.contextmanager
def compile_notice(console: Console) -> Iterator[object]:
    """Say once, on stderr, when numba starts compiling (a fresh install's first run).

    The planner's kernels are ``@njit(cache=True)``: without the install's ahead-of-time build
    (`planner._aot`) the first run compiles them, 35-55 s on 2 cores with nothing else to show;
    with it, or once they are in numba's on-disk cache, numba fires no ``numba:compile`` event,
    so nothing is printed.
    """
    if console.verbosity < NORMAL:
        yield None
        return
    from numba.core import event

    class Listener(event.Listener):
        def __init__(self) -> None:
            self.compiled = 0

        def on_start(self, ev) -> None:
            self.compiled += 1
            if self.compiled == 1:
                console.notice("compiling the planner's numba kernels (first run after an "
                               "install or update only: up to a minute)")

        def on_end(self, ev) -> None:
            pass

    listener = Listener()
    with event.install_listener("numba:compile", listener):
        yield listener
