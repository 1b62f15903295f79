"""Several training seeds under evaluation-time shifts: one table from shift.py results.

    python benchmarks/seeds_shift.py SHIFT.json[:seed-S] [SHIFT.json ...] [--out FILE.json]

Each argument is the ``--out`` file of one ``benchmarks/shift.py`` run (the same
reference condition; conditions missing from one file are left out of the table).
Policy names group by their ``seed-<s>`` token (dpkit.eval.seeds), so ``rgb-seed-1-k10``
and ``rgb-seed-2-k10`` are two seeds of ``rgb-k10``; ``FILE:seed-S`` gives every name
without such a token in that file the seed S (a one-seed run made before the other
seeds, e.g. its ``rgb-k10`` is seed 0).

For each policy group and condition: every seed's success, the mean and standard
deviation over seeds with a t 95 % interval of the mean (what another training seed
would give), the pooled Wilson interval of all episodes, and the drop from the
reference condition pooled over seeds (discordant episodes summed over the seeds,
exact McNemar). Between two groups under one condition: the difference of each seed
pair (seed s of one against seed s of the other, same episodes) and the pooled
discordant counts. Prints Markdown; --out writes the figures.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path

from dpkit.eval.seeds import split_name, spread
from dpkit.stats import mcnemar_p


def load(arg: str) -> tuple[dict, int | None]:
    path, seed = arg, None
    head, sep, tail = arg.rpartition(":")
    if sep and tail.startswith("seed-") and tail[5:].isdigit():
        path, seed = head, int(tail[5:])
    p = Path(path)
    if not p.is_file():
        sys.exit(f"error: {path} is not a file (give the --out JSON of benchmarks/shift.py)")
    r = json.loads(p.read_text())
    if not {"reference", "conditions", "policies", "between_policies"} <= set(r):
        sys.exit(f"error: {path} is not a benchmarks/shift.py result")
    return r, seed


def group_of(name: str, default_seed: int | None, source: str) -> tuple[str, int]:
    split = split_name(name)
    if split:
        return split
    if default_seed is None:
        sys.exit(f"error: {name} in {source} has no seed-<s> token; give the file as {source}:seed-S")
    return name, default_seed


def combine(args: list[str]) -> dict:
    results = [(a, *load(a)) for a in args]
    first, ref = results[0][1]["conditions"], results[0][1]["reference"]
    for a, r, _ in results:
        if r["reference"] != ref:
            sys.exit(f"error: {a} has the reference condition {r['reference']}, the first file {ref}")
    conds = [c for c in first if all(c in r["conditions"] for _, r, _ in results)]      # the shared ones
    dropped = sorted({c for _, r, _ in results for c in r["conditions"]} - set(conds))
    # group -> seed -> (source, name in source)
    groups: dict[str, dict[int, tuple[dict, str]]] = {}
    for a, r, seed in results:
        for name in r["policies"]:
            g, s = group_of(name, seed, a)
            if s in groups.setdefault(g, {}):
                sys.exit(f"error: seed {s} of {g} appears twice (in {a})")
            groups[g][s] = (r, name)
    single = sorted(g for g, m in groups.items() if len(m) < 2)
    groups = {g: m for g, m in groups.items() if len(m) >= 2}
    if not groups:
        sys.exit("error: no policy has two or more seeds across the files")
    out = {"reference": conds[0], "conditions": conds, "groups": {}, "between_groups": {}, "one_seed_only": single,
           "conditions_not_in_every_file": dropped}
    for g, members in groups.items():
        seeds = sorted(members)
        row = {"seeds": seeds}
        for c in conds:
            per = [members[s][0]["policies"][members[s][1]][c] for s in seeds]
            cell = {"per_seed": [{"seed": s, "successes": p["successes"], "episodes": p["episodes"],
                                  "success_rate": p["success_rate"]} for s, p in zip(seeds, per)],
                    **spread(per)}
            if c != conds[0]:
                lost = sum(p["vs_reference"]["a_only"] for p in per)
                won = sum(p["vs_reference"]["b_only"] for p in per)
                cell["vs_reference_pooled"] = {"lost": lost, "won": won, "p_value": mcnemar_p(lost, won)}
            row[c] = cell
        out["groups"][g] = row
    for a, b in itertools.combinations(groups, 2):
        common = sorted(set(groups[a]) & set(groups[b]))
        if not common:
            continue
        for c in conds:
            diffs, a_only, b_only = [], 0, 0
            for s in common:
                (ra, na), (rb, nb) = groups[a][s], groups[b][s]
                if ra is not rb:
                    sys.exit(f"error: seed {s} of {a} and of {b} come from different files; "
                             "a seed pair must share one shift.py run")
                v = ra["between_policies"].get(f"{c}: {na} vs {nb}")
                flip = v is None
                if flip:
                    v = ra["between_policies"][f"{c}: {nb} vs {na}"]
                ao, bo = (v["b_only"], v["a_only"]) if flip else (v["a_only"], v["b_only"])
                a_only, b_only = a_only + ao, b_only + bo
                diffs.append(ra["policies"][nb][c]["success_rate"] - ra["policies"][na][c]["success_rate"])
            out["between_groups"][f"{c}: {b} - {a}"] = {
                "seeds": common, "difference_per_seed": diffs, "difference_mean": sum(diffs) / len(diffs),
                f"{a}_only": a_only, f"{b}_only": b_only, "p_value": mcnemar_p(a_only, b_only)}
    return out


def pct(x: float) -> str:
    return f"{100 * x:.1f}"


def markdown(r: dict) -> str:
    conds = r["conditions"]
    lines = ["| policy | seeds | " + " | ".join(conds) + " |", "|---|---|" + "---|" * len(conds)]
    for g, row in r["groups"].items():
        cells = []
        for c in conds:
            x = row[c]
            each = " / ".join(pct(p["success_rate"]) for p in x["per_seed"])
            lo, hi = x["seed_ci95"]
            cell = (f"{each}: **{pct(x['success_mean'])} ± {pct(x['success_std'])}** "
                    f"(t [{pct(lo)}, {pct(hi)}]; pooled {pct(x['pooled_ci95'][0])}–{pct(x['pooled_ci95'][1])})")
            if "vs_reference_pooled" in x:
                v = x["vs_reference_pooled"]
                cell += f"; −{v['lost']} / +{v['won']} ep., p = {v['p_value']:.2g}"
            cells.append(cell)
        lines.append(f"| {g} | {', '.join(map(str, row['seeds']))} | " + " | ".join(cells) + " |")
    lines.append("")
    if r["conditions_not_in_every_file"]:
        lines += [f"(conditions not in every file, left out: {', '.join(r['conditions_not_in_every_file'])})", ""]
    if r["one_seed_only"]:
        lines += [f"(one seed only, left out: {', '.join(r['one_seed_only'])})", ""]
    for key, v in r["between_groups"].items():
        a, b = key.split(": ", 1)[1].split(" - ")
        diffs = ", ".join(f"{100 * d:+.1f}" for d in v["difference_per_seed"])
        lines.append(f"- {key}: per seed {diffs} points (mean {100 * v['difference_mean']:+.1f}); "
                     f"episodes won only by {a} {v[f'{a}_only']}, only by {b} {v[f'{b}_only']}, "
                     f"p = {v['p_value']:.2g}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="shift.py --out files, optionally FILE:seed-S")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    r = combine(args.results)
    print(markdown(r))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=2) + "\n")
        print(f"wrote {args.out}")
    return r


if __name__ == "__main__":
    main()
