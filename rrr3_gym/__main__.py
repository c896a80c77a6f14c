"""``python -m rrr3_gym warmup``: compile every kernel ahead (:mod:`rrr3_gym._warmup`)."""

from __future__ import annotations

import sys

USAGE = "usage: python -m rrr3_gym warmup   (compile every numba kernel ahead, into the cache)"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv in (["-h"], ["--help"]):
        print(USAGE)
        return 0
    if argv != ["warmup"]:
        print(f"{USAGE}\ngot: {' '.join(argv) or '(nothing)'}", file=sys.stderr)
        return 2
    from rrr3_gym._warmup import warmup

    return warmup()


if __name__ == "__main__":
    sys.exit(main())
