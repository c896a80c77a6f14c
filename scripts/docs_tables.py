"""The tables of the README and the docs that numbers, code or committed results define,
printed here so that none is typed by hand.

    python scripts/docs_tables.py ids                         # the registered ids
    python scripts/docs_tables.py results RRR3TrackAFCAIL-v0  # a task's headline results
    python scripts/docs_tables.py observations RRR3TrackAFCAIL-v0
    python scripts/docs_tables.py claims                      # the paper's claims (~20 s)
    python scripts/docs_tables.py metrics                     # the controllers' errors
    python scripts/docs_tables.py --write                     # refresh every generated block
    python scripts/docs_tables.py --check                     # exit 1 if one is stale

A generated block in a Markdown file is delimited by two comments; the first names the
table (the arguments above), so ``--write`` and ``--check`` know what to print there:

    <!-- generated: results RRR3TrackAFCAIL-v0 -->
    | ... the table ... |
    <!-- end generated -->

``results`` reads ``leaderboard/<task>/leaderboard.json`` (written by
``scripts/leaderboard.py``): the paper's scenario, IQM over training seeds and its 95 %
stratified-bootstrap CI. ``claims`` runs the paper's cases (:mod:`studies.reproduction`).
"""

from __future__ import annotations

import functools
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import tyro

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from rrr3_gym._cli import parse_args  # noqa: E402

BLOCK = re.compile(
    r"(<!-- generated: (?P<table>[^>]*?) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S
)
"""A generated block: its opening comment (naming the table), the table, the closing one."""

MARKDOWN_FILES = ("README.md", "docs/*.md")
"""The files whose generated blocks ``--write`` / ``--check`` refresh."""


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def ids_table() -> str:
    """Every registered task: the ideal and realistic ids, the action and the observation
    size (read from the envs themselves)."""
    import gymnasium as gym

    import rrr3_gym

    rows = []
    for base, env_id in rrr3_gym.TASKS.items():
        env = gym.make(env_id)
        action = "joint torque" if base is None else f"residual torque on {base.upper()}"
        rows.append([f"`{env_id}`", f"`{rrr3_gym.REALISTIC_TASKS[base]}`", action,
                     str(env.observation_space.shape[0])])  # fmt: skip
        env.close()
    return _table(["ideal id", "realistic id", "action", "observation size"], rows)


def _label(name: str, policy: dict) -> str:
    """A readable name of a leaderboard entry: the baseline's law, or algorithm and base."""
    if policy["kind"] == "baseline":
        return name.upper()
    base = policy.get("env_kwargs", {}).get("controller")
    algo = {"recurrent_ppo": "RecurrentPPO"}.get(policy["algo"], str(policy["algo"]).upper())
    label = f"{algo} residual on {base.upper()}" if base else f"{algo} from scratch"
    # the leaderboard's names carry the memory and the critic (history<k>, _asym)
    extras = [f"{k}-step history" for k in re.findall(r"history(\d+)", name)]
    extras += ["privileged critic"] if "_asym" in name else []
    label += f", {' + '.join(extras)}" if extras else ""
    return label + (" (learned nothing)" if policy.get("learned_nothing") else "")


def _estimate(entry: dict, digits: int, seeds: int) -> str:
    iqm, (low, high) = entry["iqm"], entry["ci"]
    return (
        f"{iqm:.{digits}f}"
        if seeds <= 1
        else f"{iqm:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"
    )


def results_table(task: str, scenario: str = "paper") -> str:
    """``scenario``'s row of every policy of ``leaderboard/<task>/leaderboard.json``."""
    board = json.loads((ROOT / "leaderboard" / task / "leaderboard.json").read_text())
    rows = []
    for name, policy in board["policies"].items():
        s = policy["scenarios"][scenario]
        seeds = len(policy.get("seeds") or [])
        rows.append([_label(name, policy), str(seeds) if seeds else "-",
                     _estimate(s["rms_position_error_mm"], 3, seeds),
                     _estimate(s["reward"], 1, seeds), f"{s['failures']}/{s['episodes']}"])  # fmt: skip
    header = ["policy", "seeds", "RMS position error [mm]", "return", "failures"]
    return _table(header, rows)


def observations_table(task: str) -> str:
    """The observation layout of ``task``: entry indices, their ``observation_names``, scale
    and unit (raw value = observation entry x scale)."""
    import gymnasium as gym

    import rrr3_gym  # noqa: F401  (registers the ids)

    env = gym.make(task)
    rows = []
    names = env.unwrapped.observation_names
    # (name, start, size, scale, unit) per field; observation_names has one name per entry
    for _, start, size, scale, unit in env.unwrapped.core.obs_fields:
        index = str(start) if size == 1 else f"{start}-{start + size - 1}"
        shown = f"`{names[start]}`" + (f" … `{names[start + size - 1]}`" if size > 1 else "")
        rows.append([index, shown, f"{scale:g}", unit])
    env.close()
    return _table(["entries", "observation_names", "scale", "unit"], rows)


@functools.cache
def _paper_cases() -> dict:
    """The simulated cases of scripts/reproduce.py (run once per process)."""
    from studies.reproduction import simulate

    return simulate()


def claims_table() -> str:
    """The paper's claims with the measured verdicts (the cases of scripts/reproduce.py)."""
    from studies.reproduction import evaluate_claims

    claims = evaluate_claims(_paper_cases())
    rows = [[c["id"], c["figure"], c["claim"], f"**{c['verdict']}**"] for c in claims]
    return _table(["claim", "paper", "statement", "measured"], rows)


def metrics_table() -> str:
    """Errors and peak torque of every controller of scripts/reproduce.py, with and without
    the paper's disturbance (the table of claims.md)."""
    from studies.reproduction import metrics_table as rows_of

    rows = [[r["controller"], r["disturbance"], f"{r['rms_position_mm']:.2f}",
             f"{r['last_second_rms_position_mm']:.2f}", f"{r['rms_orientation_mrad']:.2f}",
             f"{r['rms_joint_mrad']:.2f}", f"{max(r['peak_torque_nm']):.1f}"]
            for r in rows_of(_paper_cases())]  # fmt: skip
    header = ["controller", "disturbance", "RMS position [mm]", "last-second RMS position [mm]",
              "RMS orientation [mrad]", "RMS joint [mrad]", "peak torque [Nm]"]  # fmt: skip
    return _table(header, rows)


TABLES = {"ids": ids_table, "results": results_table, "observations": observations_table,
          "claims": claims_table, "metrics": metrics_table}  # fmt: skip


def render(spec: str) -> str:
    """The table named by ``spec`` ("results RRR3TrackAFCAIL-v0", ...)."""
    name, *args = spec.split()
    if name not in TABLES:
        raise SystemExit(f"unknown table {name!r}: expected one of {sorted(TABLES)}")
    return TABLES[name](*args)


def refresh(text: str, cache: dict) -> str:
    """``text`` with every generated block's table printed again (``cache``: spec -> table)."""

    def body(match):
        spec = match["table"].strip()
        if spec not in cache:
            cache[spec] = render(spec)
        return match.group(1) + cache[spec] + match.group(4)

    return BLOCK.sub(body, text)


def markdown_files() -> list[Path]:
    return sorted(p for pattern in MARKDOWN_FILES for p in ROOT.glob(pattern))


@dataclass
class Args:
    table: tyro.conf.Positional[tuple[str, ...]] = ()
    """the table to print: ids | results TASK [SCENARIO] | observations TASK | claims | metrics"""
    write: bool = False
    """rewrite every generated block of README.md and docs/*.md in place"""
    check: bool = False
    """print the files whose generated blocks are stale and exit 1 if there is one"""


def main(args: Args) -> int:
    if not (args.write or args.check):
        if not args.table:
            raise SystemExit(
                "name a table (ids | results TASK [SCENARIO] | observations TASK | claims | metrics), or give --write / --check"
            )
        print(render(" ".join(args.table)), end="")
        return 0
    cache: dict = {}
    stale = []
    for path in markdown_files():
        text = path.read_text()
        new = refresh(text, cache)
        if new != text:
            stale.append(path.relative_to(ROOT))
            if args.write:
                path.write_text(new)
    for path in stale:
        print(f"{'rewrote' if args.write else 'stale'}: {path}")
    return 1 if stale and args.check else 0


if __name__ == "__main__":
    sys.exit(main(parse_args(Args, description=__doc__.split("\n\n")[0])))
