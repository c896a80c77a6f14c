"""The README and the documentation site: the site builds cleanly, every Python block runs
as written, the generated tables are current, the README stays short, and no file of the
repository refers to the project's internal tracker or people.

A Python block is run in a fresh namespace from the repository root, so it must be
self-contained. An HTML comment on the line before a block changes that:

- ``<!-- snippet: requires MODULE -->``: skipped (and reported) when MODULE is not
  installed, e.g. a client library outside the project's extras;
- ``<!-- snippet: no-run REASON -->``: not run, for a block that cannot run in a test (a
  training of hours); the reason is required.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys

import pytest
from conftest import ROOT, load_script

MARKDOWN = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
README_LIMIT = 15_000  # bytes
FENCE = re.compile(r"^```(?P<lang>[\w+-]*)[^\n]*\n(?P<code>.*?)^```[ \t]*$", re.S | re.M)
DIRECTIVE = re.compile(r"<!-- snippet: (?P<kind>requires|no-run)\s*(?P<arg>.*?)\s*-->\s*$")


def python_blocks():
    """(file, line, code, directive or None) of every ```python block."""
    blocks = []
    for path in MARKDOWN:
        text = path.read_text()
        for match in FENCE.finditer(text):
            if match["lang"] != "python":
                continue
            line = text.count("\n", 0, match.start()) + 1
            before = text[: match.start()].rstrip("\n").rsplit("\n", 1)[-1]
            directive = DIRECTIVE.search(before)
            blocks.append((path.relative_to(ROOT).as_posix(), line, match["code"], directive))
    return blocks


BLOCKS = python_blocks()


def test_the_snippet_runner_finds_the_blocks():
    """The fence pattern sees the README's blocks (a broken pattern would run nothing)."""
    readme = [b for b in BLOCKS if b[0] == "README.md"]
    assert len(readme) >= 3
    assert all("import" in code for _, _, code, _ in readme)
    assert len({b[0] for b in BLOCKS}) >= 5  # README and several docs pages


# A block that needs an extra the fast tier does not install (`requires jax`) runs in that
# extra's tier (the `jax` marker), so CI runs it after the fast tier skipped it
_EXTRA_MARKS = {"jax": pytest.mark.jax, "brax": pytest.mark.jax}


def _block_param(block):
    path, line, _, directive = block
    wants = directive["arg"] if directive is not None and directive["kind"] == "requires" else ""
    marks = [_EXTRA_MARKS[wants]] if wants in _EXTRA_MARKS else []
    return pytest.param(*block, marks=marks, id=f"{path}:{line}")


@pytest.mark.parametrize("path, line, code, directive", [_block_param(b) for b in BLOCKS])
def test_python_block_runs_as_written(path, line, code, directive, monkeypatch):
    if directive is not None:
        if directive["kind"] == "no-run":
            assert directive["arg"], f"{path}:{line}: a no-run block must say why"
            pytest.skip(f"not run: {directive['arg']}")
        if importlib.util.find_spec(directive["arg"]) is None:
            pytest.skip(f"needs {directive['arg']}, not installed")
    monkeypatch.chdir(ROOT)
    namespace = {"__name__": "__snippet__"}
    exec(compile(code, f"{path}:{line}", "exec"), namespace)


def test_readme_is_short():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= README_LIMIT, f"README.md is {size} bytes, limit {README_LIMIT}"


def test_readme_links_and_figure_exist():
    """Every relative link and image of the README points at a file or folder of the repo
    (the docs pages' own links are checked by mkdocs build --strict)."""
    targets = re.findall(r"\]\(([^)#\s]+)[^)]*\)", (ROOT / "README.md").read_text())
    relative = [t for t in targets if "://" not in t]
    assert "docs/figures/env_frame.png" in relative and "docs/environment.md" in relative
    missing = [t for t in relative if not (ROOT / t).exists()]
    assert not missing, f"README links to missing files: {missing}"


def test_generated_tables_are_current():
    """Every table between ``<!-- generated: ... -->`` markers is what
    ``scripts/docs_tables.py`` prints now (``--write`` refreshes them)."""
    tables = load_script("scripts/docs_tables.py")
    cache: dict = {}
    stale = [
        p.name
        for p in tables.markdown_files()
        if tables.refresh(p.read_text(), cache) != p.read_text()
    ]
    assert cache, "no generated block found"
    assert not stale, (
        f"stale generated tables in {stale}: run python scripts/docs_tables.py --write"
    )


def test_generated_block_detects_a_changed_table():
    tables = load_script("scripts/docs_tables.py")
    text = "<!-- generated: results RRR3TrackAFCAIL-v0 -->\n| typed by hand |\n<!-- end generated -->\n"
    fresh = tables.refresh(text, {})
    assert "| typed by hand |" not in fresh and "PPO residual on AFCAIL" in fresh


def _mkdocs_ready() -> bool:
    return all(importlib.util.find_spec(m) for m in ("mkdocs", "material", "mkdocstrings_handlers"))


@pytest.mark.slow  # the [docs] extra is installed by make test-all
@pytest.mark.skipif(not _mkdocs_ready(), reason="needs the [docs] extra")
def test_mkdocs_build_strict(tmp_path):
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-4000:]
    assert (tmp_path / "index.html").exists() and (
        tmp_path / "api" / "envs" / "index.html"
    ).exists()


# --- internal references --------------------------------------------------------------------
# Each pattern is written so that this file's own source does not match it.
INTERNAL = {
    "an issue number": re.compile(r"\bissues?\s*#?[0-9]+", re.I),
    "the tracker's issue": re.compile(r"\bissu[e]'s\b|\b(the|this|that) issue\b", re.I),
    "a PR number": re.compile(r"\bPR\s*#?[0-9]+|\bpull reques[t]", re.I),
    "a #number": re.compile(r"(?:^|[\s(\[])#[0-9]{1,4}\b", re.M),
    "a person": re.compile(r"\beng[i]neers?\b|\bthe lea[d]\b|\bcolleagues?\b|\bowners?'", re.I),
    "a work session": re.compile(r"\b(a|this|the|that|another|other) sessio[n]\b", re.I),
    "the internal spec": re.compile(
        r"\bSP[E]C\b|\u00a7|\bCOMM[O]N\.md|\bBRI[E]F\.md|/wor[k]/"
        # a test named after the spec (the guard above sees only the capital word)
        r"|(?i:match(?:es)?[_ ](?:the[_ ])?spe[c](?:\b|_)|(?:\b|_)spe[c][_ ]values?\b)"
    ),
    "a work wave": re.compile(r"\b(first|second|third|this|next|earlier|later) wav[e]\b", re.I),
    "a branch": re.compile(
        r"\b(tidy|speed|core|docs|learn|main|other|another|this) branc[h]\b|\bon mai[n]\b", re.I
    ),
}


def _tracked_text_files():
    listed = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split("\n")  # fmt: skip
    for name in filter(None, listed):
        path = ROOT / name
        if not path.is_file() or path.is_symlink():
            continue
        with path.open("rb") as file:
            head = file.read(8192)
            if b"\0" in head:  # binary (figures, models): not read further
                continue
            data = head + file.read()
        try:
            yield name, data.decode("utf-8")
        except UnicodeDecodeError:
            continue


KEYWORDS = (
    "issu",
    "pr",
    "pull",
    "#",
    "eng",
    "lea",
    "colleag",
    "owner",
    "sessio",
    "sp",
    "\u00a7",
    "comm",
    "bri",
    "/wor",
    "wav",
    "branc",
    "mai",
)
"""A lowercase piece of every pattern's match: a line with none of them cannot match (a
cheap filter before the regular expressions; each piece is cut so this line matches none)."""


def internal_references(files) -> list[str]:
    """``file:line: (what) text`` of every line that matches a pattern of INTERNAL."""
    hits = []
    for name, text in files:
        if not any(k in text.lower() for k in KEYWORDS):
            continue
        for k, line in enumerate(text.splitlines(), 1):
            low = line.lower()
            if any(key in low for key in KEYWORDS):
                hits += [f"{name}:{k}: ({what}) {line.strip()[:100]}"
                         for what, pattern in INTERNAL.items() if pattern.search(line)]  # fmt: skip
    return hits


def test_the_internal_reference_patterns_catch_examples():
    examples = ["as measured in iss" + "ue 12", "another eng" + "ineer owns them", "(SP" + "EC \u00a71)",
                "fixed in " + "#17", "this wa" + "ve's realism work", "on the tidy bran" + "ch",
                "def test_m_matches_spe" + "c_value():", "it matches the spe" + "c"]  # fmt: skip
    assert len(internal_references([("x", line) for line in examples])) == len(examples)
    clean = [
        "the issues the command",
        "# 1 ms",
        "color='#999999'",
        "scope='session'",
        "gym.spec(id)",
        "EnvSpec.from_json(env.spec.to_json()) == env.spec",
    ]
    assert internal_references([("x", line) for line in clean]) == []


def test_no_internal_references_in_the_repository():
    """Code, docs, data and every --help text (they are written in the source files) name no
    issue numbers, people, internal documents or branches."""
    hits = internal_references(_tracked_text_files())
    assert not hits, f"{len(hits)} internal references:\n" + "\n".join(hits)
