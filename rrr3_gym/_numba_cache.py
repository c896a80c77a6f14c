"""Where numba caches the compiled kernels: a folder keyed by the kernels' source.

Numba's on-disk cache (``cache=True``) is invalidated only by a change of the decorated
function's own file: a kernel that calls a function of another file keeps its stale
machine code when only that other file changes (observed here: the frame kernel kept running
an old ``_kernels.py``; the kernels call across the modules of the ``_kernels`` package
too). Keying the cache folder by a hash of every kernel file makes any change compile
afresh. A user's ``NUMBA_CACHE_DIR`` is the root under which that keyed folder goes
(``$NUMBA_CACHE_DIR/rrr3_gym/numba-<hash>``), so it cannot serve stale kernels either.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

_KERNEL_FILES = (
    "_kernels/__init__.py",
    "_kernels/closure.py",
    "_kernels/noc.py",
    "_kernels/fast.py",
    "_kernels/layout.py",
    "_kernels/plant.py",
    "_kernels/lanes.py",
    "_kernels/batch.py",
    "_jit.py",
    "_model.py",
    "_noise.py",
    "_sensing.py",
    "envs/_frame_layout.py",
    "envs/_frame_measure.py",
    "envs/_frame_kernel.py",
    "envs/terms.py",
)
"""Kernel files of this package; every ``controllers/*.py`` (the compiled laws and their
dispatch) is hashed too (:func:`kernel_files`)."""


def kernel_files() -> list[Path]:
    here = Path(__file__).resolve().parent
    laws = sorted((here.parent / "controllers").glob("*.py"))
    return [here / name for name in _KERNEL_FILES] + laws


def _configure() -> None:
    digest = hashlib.sha1()
    for path in kernel_files():
        digest.update(path.read_bytes())
    base = Path(
        os.environ.get("NUMBA_CACHE_DIR")
        or os.environ.get("XDG_CACHE_HOME")
        or Path.home() / ".cache"
    )
    numba.config.CACHE_DIR = str(base / "rrr3_gym" / f"numba-{digest.hexdigest()[:16]}")


_configure()
