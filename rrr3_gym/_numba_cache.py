"""Where numba caches the compiled kernels: a folder keyed by the kernels' source.

Numba's on-disk cache (``cache=True``) is invalidated only by a change of the decorated
function's own file: a kernel that calls a function of another file keeps its stale
machine code when only that other file changes (observed here: the frame kernel kept running
an old ``_kernels.py``). Keying the cache folder by a hash of every kernel file makes any
change compile afresh. A user's ``NUMBA_CACHE_DIR`` is left alone.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_KERNEL_FILES = (
    "_kernels.py",
    "_noise.py",
    "_sensing.py",
    "envs/_control_kernels.py",
    "envs/_frame_kernel.py",
)


def _configure() -> None:
    if os.environ.get("NUMBA_CACHE_DIR"):
        return
    here = Path(__file__).resolve().parent
    digest = hashlib.sha1()
    for name in _KERNEL_FILES:
        digest.update((here / name).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    numba.config.CACHE_DIR = str(base / "rrr3_gym" / f"numba-{digest.hexdigest()[:16]}")


_configure()
