"""Paired comparison of two evaluations of the same seeded episodes.

    python benchmarks/paired.py RUN_A/POLICY_A RUN_B/POLICY_B [--shared] [--out FILE.json]

Each argument is a policy folder of a `dpkit eval` run (the one that holds
`episodes.jsonl`). Prints both success rates, the episodes only one of them wins and
the exact McNemar p-value (dpkit.stats.paired_comparison). Both runs must hold the
same episodes; with `--shared` the comparison uses the episodes they share (e.g. the
first 200 of a 300-episode run against a 200-episode run of the same --seed) and says
how many of each it left out.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dpkit.eval.episodes import episode_successes
from dpkit.stats import paired_comparison


def successes(folder: Path) -> dict[tuple[int, int], bool]:
    """(episode index, episode seed) -> success: runs with another --seed share no key."""
    path = folder / "episodes.jsonl"
    if not path.is_file():
        sys.exit(f"error: {path} not found (give a policy folder of a dpkit eval run)")
    return episode_successes(path)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--shared", action="store_true", help="compare on the episodes both runs hold")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    a, b = successes(args.a), successes(args.b)
    if args.shared:
        keys = set(a) & set(b)
        if not keys:
            sys.exit("error: the two runs share no episode (same --seed?)")
        left_out = {"a": len(a) - len(keys), "b": len(b) - len(keys)}
        a, b = {k: a[k] for k in keys}, {k: b[k] for k in keys}
        if any(left_out.values()):
            print(f"on the {len(keys)} shared episodes (left out: {left_out['a']} of a, {left_out['b']} of b)")
    try:
        r = paired_comparison(a, b)
    except ValueError as e:
        sys.exit(f"error: {e}")
    r = {"a": str(args.a), "b": str(args.b), "a_successes": sum(a.values()), "b_successes": sum(b.values()), **r}
    if args.shared:
        r["left_out"] = left_out
    print(f"{args.a}: {r['a_successes']}/{r['episodes']}   {args.b}: {r['b_successes']}/{r['episodes']}")
    print(f"won by a only: {r['a_only']}, by b only: {r['b_only']}, by both: {r['both']}; "
          f"exact McNemar p = {r['p_value']:.4g}")
    if args.out:
        args.out.write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
