"""The test tiers install what their tests import (tests/tiers.py).

The fast tier runs where only the ``[test]`` extra is installed (``make test`` on a fresh
clone); these tests check the check that guards it, and one of them builds such an
environment from nothing and runs the fast tier's collection and its Ray-adjacent module in
it (slow: a full install)."""

from __future__ import annotations

import os
import subprocess
import sys
import venv

import pytest
import tiers
from conftest import ROOT


def test_the_fast_extras_reach_the_learning_stack_but_not_ray_or_jax():
    fast = tiers.required_distributions()
    assert {"rrr3-gym", "numba", "torch", "stable-baselines3", "rliable", "mujoco"} <= fast
    assert not {"ray", "jax", "brax", "mkdocs"} & fast
    # the core install alone has no learning stack
    assert "torch" not in tiers.required_distributions(extras=())
    assert {"ray", "jax"} <= tiers.required_distributions(extras=("sweep", "jax"))


def test_an_import_outside_the_extras_is_named_with_its_distribution():
    # torch is installed in every test environment but is no core dependency
    assert tiers.foreign_imports({"torch", "numpy", "json"}, extras=()) == {"torch": ["torch"]}
    assert tiers.foreign_imports({"torch.nn", "numpy"}) == {}


def test_the_recorder_sees_the_project_s_imports_not_a_library_s(tmp_path, monkeypatch):
    root, outside = tmp_path / "repo", tmp_path / "site"
    root.mkdir()
    outside.mkdir()
    (root / "project_mod_zz.py").write_text(
        "import importlib.util\nimport library_mod_zz\ntry:\n    import asked_by_project_zz\n"
        "except ImportError:\n    pass\nimportlib.util.find_spec('probed_by_project_zz')\n"
    )
    (outside / "library_mod_zz.py").write_text(
        "try:\n    import asked_by_library_zz\nexcept ImportError:\n    pass\n"
    )
    monkeypatch.syspath_prepend(str(outside))
    monkeypatch.syspath_prepend(str(root))
    recorder = tiers.ImportRecorder(root)
    monkeypatch.setattr(sys, "meta_path", [recorder, *sys.meta_path])
    for name in ("project_mod_zz", "library_mod_zz"):
        monkeypatch.delitem(sys.modules, name, raising=False)
    __import__("project_mod_zz")
    assert {"library_mod_zz", "asked_by_project_zz"} <= recorder.names
    assert "asked_by_library_zz" not in recorder.names
    # a probe is no import: a test that skips without the [docs] extra asks find_spec
    assert "probed_by_project_zz" not in recorder.names


@pytest.mark.slow
def test_a_fresh_environment_with_the_fast_extras_runs_the_fast_tier(tmp_path):
    """``pip install -c constraints.txt -e .[test]`` into a new virtual environment, then
    the fast tier's collection (every test module imports) and the sweep tests that once
    needed Ray there (they failed on a fresh clone while the full environment passed)."""
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    python = env_dir / "bin" / "python"
    environ = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    pip = [str(python), "-m", "pip", "install", "-q", "--no-compile", "-c", "constraints.txt"]
    subprocess.run([*pip, "-e", ".[test]"], cwd=ROOT, env=environ, check=True, timeout=1200)
    assert subprocess.run([str(python), "-c", "import ray"], env=environ).returncode != 0
    pytest_cmd = [str(python), "-m", "pytest", "-q", "--tier", "fast", "-p", "no:cacheprovider"]
    collected = subprocess.run([*pytest_cmd, "--collect-only"], cwd=ROOT, env=environ,
                               capture_output=True, text=True, timeout=900)  # fmt: skip
    assert collected.returncode == 0, collected.stdout[-3000:] + collected.stderr[-3000:]
    ran = subprocess.run([*pytest_cmd, "tests/test_sweep.py", "tests/test_tiers.py"], cwd=ROOT,
                         env=environ, capture_output=True, text=True, timeout=900)  # fmt: skip
    assert ran.returncode == 0, ran.stdout[-3000:] + ran.stderr[-3000:]
