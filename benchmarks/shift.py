"""How much a shift at evaluation time costs each policy, paired on the same episodes.

    python benchmarks/shift.py PLAIN_RUN [SHIFTED_RUN ...] [--out FILE.json]

Each argument is the output folder of one `dpkit eval` run (the folder that holds one
sub-folder per policy, each with `episodes.jsonl`); the first is the reference
condition, usually the plain task, the others the same checkpoints and the same
evaluation seed under a `--vary` set. Because an episode's cube placement depends only
on its seed, episode i is the same start in every condition and only the drawn
variation differs, so the drop of each policy from the first run is tested pairwise
(exact McNemar, dpkit.stats.paired_comparison). Within each run, every pair of
policies is compared the same way (with the plain run alone, only that). Prints a
Markdown table; --out writes the figures.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

from dpkit.eval.episodes import episode_successes
from dpkit.stats import paired_comparison, wilson_interval


def policies(run: Path) -> dict[str, dict[tuple[int, int], bool]]:
    """Policy folder name -> {(episode, seed): success} of one evaluation run."""
    if not run.is_dir():
        sys.exit(f"error: {run} is not a folder (give the output folder of a dpkit eval run)")
    out = {}
    for folder in sorted(p for p in run.iterdir() if (p / "episodes.jsonl").is_file()):
        out[folder.name] = episode_successes(folder / "episodes.jsonl")
    if not out:
        sys.exit(f"error: {run} holds no policy folder with episodes.jsonl")
    return out


def rate(s: dict) -> dict:
    k, n = sum(s.values()), len(s)
    lo, hi = wilson_interval(k, n)
    return {"successes": k, "episodes": n, "success_rate": k / n, "ci95": [lo, hi]}


def compare(runs: list[Path]) -> dict:
    data = {r.name: policies(r) for r in runs}
    if len(data) != len(runs):
        sys.exit("error: two runs share a folder name; give distinct evaluation folders")
    ref = runs[0].name
    names = [n for n in data[ref] if all(n in d for d in data.values())]
    if not names:
        sys.exit(f"error: no policy folder is in every run ({ref} has {', '.join(data[ref])})")
    result = {"reference": ref, "conditions": list(data), "policies": {}, "between_policies": {}}
    for name in names:
        row = {}
        for cond, d in data.items():
            row[cond] = rate(d[name])
            if cond != ref:
                try:
                    row[cond]["vs_reference"] = paired_comparison(data[ref][name], d[name])
                except ValueError as e:
                    sys.exit(f"error: {name} in {ref} vs {cond}: {e}")
        result["policies"][name] = row
    for cond, d in data.items():
        for a, b in itertools.combinations(names, 2):
            try:
                result["between_policies"][f"{cond}: {a} vs {b}"] = paired_comparison(d[a], d[b])
            except ValueError as e:
                sys.exit(f"error: {a} vs {b} in {cond}: {e}")
    return result


def markdown(r: dict) -> str:
    conds = r["conditions"]
    lines = ["| policy | " + " | ".join(conds) + " |", "|---|" + "---|" * len(conds)]
    for name, row in r["policies"].items():
        cells = []
        for c in conds:
            x = row[c]
            cell = f"{100 * x['success_rate']:.1f} % [{100 * x['ci95'][0]:.1f}, {100 * x['ci95'][1]:.1f}]"
            if "vs_reference" in x:
                v = x["vs_reference"]
                cell += f" (−{v['a_only']} / +{v['b_only']} episodes, p = {v['p_value']:.2g})"
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    for c in conds:
        for a, b in itertools.combinations(r["policies"], 2):
            key = f"{c}: {a} vs {b}"
            v = r["between_policies"][key]
            lines.append(f"- {key}: won only by {a} {v['a_only']}, only by {b} {v['b_only']}, p = {v['p_value']:.2g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    r = compare(args.runs)
    print(markdown(r))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=2) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
