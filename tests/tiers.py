"""The test tiers and what each may import.

The fast tier (``make test``: ``pytest --tier fast``) runs in a virtual environment that
holds only the package's ``[test]`` extra (and what it requires); the full tier
(``make test-all``) adds ``[sweep]``, ``[docs]`` and ``[jax]``. A fast-tier test that
imports something only the full tier installs passes where everything is installed and
fails on a newcomer's fresh clone, so a fast-tier run checks, once its tests have run,
that every third-party module that the project's code or its tests imported (directly: not
what a library imports of its own accord, e.g. torch's optional ``opt_einsum``) comes from a
distribution the ``[test]`` extra requires (:class:`ImportRecorder`, :func:`foreign_imports`);
it fails the run otherwise.
"""

from __future__ import annotations

import importlib.metadata as md
import re
import sys
from pathlib import Path

from packaging.requirements import Requirement

PROJECT = "rrr3-gym"
ROOT = Path(__file__).resolve().parents[1]
FAST_EXTRAS = ("test",)
"""The extras ``make test`` installs (``[test]`` requires ``[tools]``, which requires ``[rl]``)."""
FAST_MARKERS = "not slow and not jax"
"""The fast tier's marker expression: no trainings past a smoke step, no Ray, MuJoCo
comparisons or docs builds (``slow``), no JAX backend (``jax``, the ``[jax]`` extra)."""
# Installers' and interpreters' own packages that any environment holds (they import
# themselves, e.g. setuptools' distutils hook), whichever extras were asked for.
_ALWAYS_THERE = frozenset({"pip", "setuptools", "wheel", "packaging"})


class ImportRecorder:
    """A ``sys.meta_path`` finder that finds nothing: it records the top-level name of each
    import statement executed by a file under ``root`` (the repository: the package, the
    agents, the scripts and the tests; not its virtual environment), then lets the real
    finders do the work."""

    def __init__(self, root: Path) -> None:
        self.root = str(Path(root).resolve())
        self.excluded = tuple(str(Path(root).resolve() / d) for d in (".venv", "build"))
        self.names: set[str] = set()

    def find_spec(self, name, path=None, target=None):
        if path is None:  # a top-level import: who asked for it?
            frame = sys._getframe(1)
            while frame is not None and frame.f_code.co_filename.startswith("<frozen"):
                if (
                    frame.f_code.co_name == "find_spec"
                    and "importlib.util" in frame.f_code.co_filename
                ):
                    return None  # a probe (importlib.util.find_spec), e.g. a skipif: no import
                frame = frame.f_back  # importlib's own frames
            where = frame.f_code.co_filename if frame is not None else ""
            if where.startswith(self.root) and not where.startswith(self.excluded):
                self.names.add(name)
        return None

    def install(self) -> ImportRecorder:
        sys.meta_path.insert(0, self)
        return self


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requires(name: str) -> list[str]:
    """The requirement lines of distribution ``name``: this checkout's ``pyproject.toml``
    for the project (an editable install's metadata is as old as its install), the installed
    metadata for every other."""
    if name == PROJECT:
        try:
            import tomllib
        except ImportError:  # Python 3.10: the installed metadata
            pass
        else:
            project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
            lines = list(project.get("dependencies", []))
            for extra, reqs in project.get("optional-dependencies", {}).items():
                lines += [f'{r}; extra == "{extra}"' for r in reqs]
            return lines
    return md.distribution(name).requires or []


def required_distributions(extras=FAST_EXTRAS, project: str = PROJECT) -> frozenset[str]:
    """Normalized names of every distribution that installing ``project[extras]`` pulls in,
    ``project`` included: its requirements' closure, with each requirement's markers
    evaluated for the extras it was reached through (``rrr3-gym[test]`` -> ``[tools]`` ->
    ``[rl]`` -> ``torch`` -> ...)."""
    seen: set[str] = set()
    stack = [(_norm(project), frozenset(extras))]
    visited = set()
    while stack:
        name, wanted = stack.pop()
        if (name, wanted) in visited:
            continue
        visited.add((name, wanted))
        seen.add(name)
        try:
            requires = _requires(name)
        except md.PackageNotFoundError:
            continue  # required but absent: the import check cannot blame it
        environments = [{"extra": e} for e in wanted] or [{"extra": ""}]
        for line in requires:
            req = Requirement(line)
            if req.marker is None or any(req.marker.evaluate(e) for e in environments):
                stack.append((_norm(req.name), frozenset(req.extras)))
    return frozenset(seen)


def foreign_imports(modules, extras=FAST_EXTRAS) -> dict[str, list[str]]:
    """The top-level modules among ``modules`` (names, e.g. an :class:`ImportRecorder`'s)
    that come only from distributions outside ``required_distributions(extras)``:
    {module: [distributions]}. Standard-library and project modules belong to no
    distribution and are never listed."""
    allowed = required_distributions(extras) | _ALWAYS_THERE
    owners = md.packages_distributions()
    foreign = {}
    for top in sorted({m.partition(".")[0] for m in modules}):
        dists = {_norm(d) for d in owners.get(top, ())}
        if dists and not dists & allowed:
            foreign[top] = sorted(dists)
    return foreign
