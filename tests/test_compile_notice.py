"""The one-time compile speaks (rrr3_gym._compile_notice) and can be done ahead
(``python -m rrr3_gym warmup``): each in fresh processes over their own numba cache."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTICE = "rrr3_gym: compiling the numba kernels"
DONE = "rrr3_gym: compiled "

# one small kernel: its first call compiles (cold cache) or loads it (warm)
WRAP = "import rrr3_gym._jit as j; j.wrap(0.5)"


def _python(code: str, cache: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    command = [sys.executable, *args] if args else [sys.executable, "-c", code]
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=900,
                          cwd=ROOT)  # fmt: skip


def test_the_notice_comes_on_a_cold_cache_and_not_on_a_warm_one(tmp_path):
    cold = _python(WRAP, tmp_path)
    assert cold.returncode == 0, cold.stderr
    lines = cold.stderr.splitlines()
    (notice,) = [ln for ln in lines if ln.startswith(NOTICE)]
    # what compiles, once per machine and version, how long, where the cache is, the way ahead
    assert "once per machine" in notice and "~1 min" in notice
    assert str(tmp_path / "rrr3_gym") in notice and "python -m rrr3_gym warmup" in notice
    (done,) = [ln for ln in lines if ln.startswith(DONE)]
    assert lines.index(notice) < lines.index(done) and " s (cached in " in done
    warm = _python(WRAP, tmp_path)  # the same cache: loaded, not compiled
    assert warm.returncode == 0, warm.stderr
    assert NOTICE not in warm.stderr and DONE not in warm.stderr


def test_the_notice_can_be_silenced_through_logging(tmp_path):
    quiet = "import logging; logging.getLogger('rrr3_gym.compile').setLevel(logging.WARNING); "
    run = _python(quiet + WRAP, tmp_path)
    assert run.returncode == 0, run.stderr
    assert NOTICE not in run.stderr and DONE not in run.stderr


def test_the_command_line_names_its_one_command(capsys):
    from rrr3_gym.__main__ import main

    assert main(["bogus"]) == 2
    assert "usage: python -m rrr3_gym warmup" in capsys.readouterr().err
    assert main(["--help"]) == 0


COUNT_COMPILES = """
from numba.core import event
compiled = []
class L(event.Listener):
    def on_start(self, ev):
        compiled.append(ev.data["dispatcher"].py_func.__qualname__)
    def on_end(self, ev):
        pass
event.register("numba:compile", L())
from rrr3_gym._warmup import _workload
_workload()
print("COMPILED", sorted(set(compiled)))
"""


@pytest.mark.slow
def test_warmup_leaves_nothing_to_compile(tmp_path):
    """On an empty cache ``warmup`` compiles (exit 0, the notice on stderr); a later process
    doing all the warmup's work (every id, single and vector env serial and threaded, the
    Simulator) then compiles nothing and prints no notice."""
    first = _python("", tmp_path, "-m", "rrr3_gym", "warmup")
    assert first.returncode == 0, first.stderr[-3000:]
    assert NOTICE in first.stderr and "every kernel compiled or loaded in" in first.stdout
    again = _python(COUNT_COMPILES, tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "COMPILED []" in again.stdout, again.stdout
    assert NOTICE not in again.stderr
