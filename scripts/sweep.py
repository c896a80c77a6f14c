"""Run a sweep of train.py on Ray Tune from a yaml config (agents.sweep; README "Sweeps").

    python scripts/sweep.py sweeps/ppo_seeds.yaml                    # embedded local Ray
    python scripts/sweep.py sweeps/ppo_seeds.yaml --address 10.0.0.1:6379   # join a cluster
    python scripts/sweep.py sweeps/ppo_seeds.yaml --resume           # after the driver died
    python scripts/sweep.py sweeps/ppo_search.yaml --storage-path s3://bucket/sweeps

Every finished trial is a run folder <storage>/<name>/runs/<trial>/ (as train.py --out
writes it); the sweep's table is <storage>/<name>/summary.md (and .csv). Exit status 1 if
a trial failed (its retries exhausted); trials that ASHA stopped early are no failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # runnable from a checkout without installing
    sys.path.insert(0, str(ROOT))

from agents.sweep import _tables, run_sweep  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("config", help="the sweep's yaml file (see sweeps/)")
    parser.add_argument("--address", default=None,
                        help="a running Ray cluster's HEAD_IP:6379 (or 'auto'); default: an embedded local Ray")  # fmt: skip
    parser.add_argument("--resume", action="store_true",
                        help="continue the sweep of this config after its driver died (finished trials are kept)")  # fmt: skip
    parser.add_argument("--storage-path", default=None,
                        help="where results go (a shared folder or a bucket URI); overrides the config's storage_path")  # fmt: skip
    parser.add_argument("--verbose", type=int, default=1, choices=(0, 1, 2, 3),
                        help="Tune's progress output (2: also the trials' own output)")  # fmt: skip
    args = parser.parse_args(argv)
    rows = run_sweep(args.config, address=args.address, resume=args.resume,
                     storage_path=args.storage_path, verbose=args.verbose)  # fmt: skip
    print(_tables(rows)[1])
    return 0 if rows and all(r["status"] != "error" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
