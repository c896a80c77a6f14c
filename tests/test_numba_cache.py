"""The numba cache folder is keyed by every kernel file, so a change to any of them (say
_kernels/lanes.py, called by the frame kernel) cannot leave stale machine code behind."""

import hashlib
from pathlib import Path

import numba

import rrr3_gym._numba_cache as nc
import rrr3_gym.envs._frame_kernel  # noqa: F401  (imports all kernel modules)


def test_cache_folder_is_keyed_by_all_kernel_sources(monkeypatch, tmp_path):
    root = Path(nc.__file__).resolve().parent
    laws = sorted((root.parent / "controllers").glob("*.py"))
    files = [root / f for f in nc._KERNEL_FILES] + laws
    digest = hashlib.sha1(b"".join(p.read_bytes() for p in files))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", "")
    nc._configure()
    assert numba.config.CACHE_DIR == str(tmp_path / "rrr3_gym" / f"numba-{digest.hexdigest()[:16]}")
    # every file that holds cache=True kernels (or the laws' JIT options) is in the key
    kernel_files = {
        p.resolve()
        for p in [*root.rglob("*.py"), *laws]
        if ("cache=True" in p.read_text() or "@njit(**JIT)" in p.read_text())
        and p.name != "_numba_cache.py"
    }
    assert kernel_files <= set(nc.kernel_files())
    assert (root.parent / "controllers" / "afcail.py").resolve() in kernel_files


def test_a_user_cache_dir_keeps_the_source_keyed_subfolder(monkeypatch, tmp_path):
    """NUMBA_CACHE_DIR is the root: a kernel file's change still compiles afresh there."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    nc._configure()
    key = hashlib.sha1(b"".join(p.read_bytes() for p in nc.kernel_files())).hexdigest()[:16]
    assert numba.config.CACHE_DIR == str(tmp_path / "rrr3_gym" / f"numba-{key}")
