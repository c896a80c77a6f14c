"""The one-time compile speaks: a line on stderr before numba compiles this package's
kernels, and one with the time it took, so that a first run's ~1 min of silence does not
read as a hang.

Numba compiles a kernel on its first call in a process unless its on-disk cache
(:mod:`rrr3_gym._numba_cache`) holds it: a cache hit is no compile and prints nothing. The
lines go through :mod:`logging` (logger ``"rrr3_gym.compile"``, level INFO, its own stderr
handler, not propagated), so they can be silenced::

    import logging
    logging.getLogger("rrr3_gym.compile").setLevel(logging.WARNING)

A *burst* is the kernels compiled one after another (the first ``make``, ``reset`` and
``step`` of an id compile ~20 separate functions, each a numba ``"numba:compile"`` event):
its first compile logs the notice, and once no compile has followed for
:data:`QUIET_SECONDS`, the time line is logged (from a timer thread; the interpreter waits
for it at exit).
"""

from __future__ import annotations

import logging
import sys
import threading
import time

import numba
from numba.core import event

LOGGER = logging.getLogger("rrr3_gym.compile")
QUIET_SECONDS = 1.0
"""Seconds without a compile that end a burst [s]."""

_OURS = ("rrr3_gym", "controllers")


def notice() -> str:
    """The line logged before a burst compiles."""
    return (
        "rrr3_gym: compiling the numba kernels (once per machine, rrr3-gym version and kernel "
        "source; ~20 s for one id, ~1 min for every id; cached in "
        f"{numba.config.CACHE_DIR}; `python -m rrr3_gym warmup` compiles them ahead)"
    )


class _Listener(event.Listener):
    """Counts the package's outermost compiles and times each burst of them."""

    def __init__(self) -> None:
        self.depth = 0  # nesting of compile events (a kernel compiles its callees inside)
        self.burst_start: float | None = None
        self.last_end = 0.0
        self.compiled = 0
        self.timer: threading.Timer | None = None
        self.lock = threading.Lock()

    def on_start(self, ev) -> None:
        with self.lock:
            if self.depth == 0 and _is_ours(ev):
                if self.burst_start is None:
                    LOGGER.info(notice())
                    self.burst_start = time.perf_counter()
                if self.timer is not None:
                    self.timer.cancel()
                    self.timer = None
            self.depth += 1

    def on_end(self, ev) -> None:
        with self.lock:
            self.depth -= 1
            if self.depth == 0 and self.burst_start is not None and _is_ours(ev):
                self.compiled += 1
                self.last_end = time.perf_counter()
                self.timer = threading.Timer(QUIET_SECONDS, self._burst_done)
                self.timer.start()

    def _burst_done(self) -> None:
        with self.lock:
            if self.depth or self.burst_start is None:
                return
            seconds = self.last_end - self.burst_start
            LOGGER.info(
                f"rrr3_gym: compiled {self.compiled} kernels in {seconds:.1f} s "
                f"(cached in {numba.config.CACHE_DIR})"
            )
            self.burst_start, self.compiled, self.timer = None, 0, None


def _is_ours(ev) -> bool:
    dispatcher = ev.data.get("dispatcher") if isinstance(ev.data, dict) else None
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return module.split(".")[0] in _OURS


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever ``sys.stderr`` is when it logs (as logging's last resort does),
    so a later redirection of stderr (pytest's capture, a notebook's) gets the lines."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


def _install() -> None:
    if not LOGGER.handlers:  # a library's own handler: the notice shows by default
        handler = _StderrHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        LOGGER.addHandler(handler)
        LOGGER.propagate = False
    if LOGGER.level == logging.NOTSET:  # a level the user set before the import stays
        LOGGER.setLevel(logging.INFO)
    event.register("numba:compile", _Listener())


_install()
