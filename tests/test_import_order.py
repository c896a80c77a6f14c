"""rrr3_gym's import registers the envs from controllers.registry at its end, and
controllers import rrr3_gym's kernels: the two packages import each other while one is half
loaded. That holds because neither's modules take a name of ``rrr3_gym/__init__`` at import
(only its submodules, which import at any time); these tests keep it so."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest
from conftest import ROOT


def test_no_module_imports_a_name_of_the_half_loaded_package():
    package = ROOT / "rrr3_gym"
    submodules = {p.stem for p in package.glob("*.py")} | {
        p.name for p in package.iterdir() if (p / "__init__.py").exists()
    }
    assert {"_kernels", "errors", "envs"} <= submodules
    bad = []
    for base in ("rrr3_gym", "controllers"):
        for path in sorted((ROOT / base).rglob("*.py")):
            if path == package / "__init__.py":
                continue
            for node in ast.parse(path.read_text()).body:  # module level: runs at import
                if isinstance(node, ast.ImportFrom) and node.module == "rrr3_gym":
                    names = [a.name for a in node.names if a.name not in submodules]
                    if names:
                        bad.append(f"{path.relative_to(ROOT)}: {names}")
    assert not bad, f"import a name of rrr3_gym/__init__ inside a function instead: {bad}"


@pytest.mark.parametrize(
    "first", ["controllers", "controllers._base", "rrr3_gym._kernels", "rrr3_gym.envs.layout"]
)
def test_any_module_first_registers_every_id(first):
    code = (
        f"import {first}, rrr3_gym, controllers; "
        "assert set(rrr3_gym.TASKS) == {None, *controllers.registry.names()}, rrr3_gym.TASKS"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
