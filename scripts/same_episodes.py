"""Whether two evaluations gave the same episodes, field by field (wall-clock fields aside).

    python scripts/same_episodes.py BEFORE_DIR AFTER_DIR [--out FILE]

For every policy folder the two evaluation directories share, reads both
``episodes.jsonl`` and compares each episode's record with every timing field left
out (``wall_time``, ``latencies_ms``; anything measured in wall seconds). Prints one
line per policy and writes a JSON report; exit code 1 when any episode differs. Used to
show that a refactor changes no result (the same seeded evaluation of the same saved
checkpoints before and after).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

TIMING = {"wall_time", "latencies_ms", "latency_s"}


def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in TIMING}
    if isinstance(value, list):
        return [strip(v) for v in value]
    return value


def read(path: Path) -> dict[int, dict]:
    return {r["episode"]: strip(r) for r in map(json.loads, path.read_text().splitlines())}


def compare(a_dir: Path, b_dir: Path) -> dict:
    rows = []
    for a in sorted(a_dir.glob("*/episodes.jsonl")):
        b = b_dir / a.parent.name / "episodes.jsonl"
        if not b.is_file():
            continue
        ea, eb = read(a), read(b)
        # Fields that only one side's code writes (a newer dpkit adds them) are left out and listed.
        fa = set().union(*(r.keys() for r in ea.values())) if ea else set()
        fb = set().union(*(r.keys() for r in eb.values())) if eb else set()
        only = sorted(fa ^ fb)
        ea = {i: {k: v for k, v in r.items() if k not in only} for i, r in ea.items()}
        eb = {i: {k: v for k, v in r.items() if k not in only} for i, r in eb.items()}
        differ = sorted(i for i in set(ea) | set(eb) if ea.get(i) != eb.get(i))
        rows.append({"policy": a.parent.name, "episodes": len(ea), "differ": differ,
                     "successes": [sum(r["success"] for r in ea.values()), sum(r["success"] for r in eb.values())],
                     "fields": sorted(next(iter(ea.values())).keys()) if ea else [], "fields_one_side_only": only})
    return {"a": str(a_dir), "b": str(b_dir), "policies": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--out", default="")
    args = ap.parse_args(argv)
    report = compare(Path(args.a), Path(args.b))
    for r in report["policies"]:
        print(f"{r['policy']:<16} {r['episodes']} episodes, {len(r['differ'])} differ; "
              f"successes {r['successes'][0]} / {r['successes'][1]}"
              + (f" (compared without {', '.join(r['fields_one_side_only'])}: one side only)"
                 if r["fields_one_side_only"] else ""))
    if args.out:
        Path(args.out).write_text(json.dumps(report, indent=1))
    return 1 if not report["policies"] or any(r["differ"] for r in report["policies"]) else 0


if __name__ == "__main__":
    sys.exit(main())
