"""How much of a published success rate was measured on the starts of the policy's own
demonstrations?

A recipe that records with ``seed: 0`` and evaluates with ``dpkit eval``'s former default
``--seed 0`` draws the same episode seeds for both (dpkit.seeding.episode_seed): its first
evaluation episodes start exactly where demonstrations started. Since this was found, an
evaluation reports it itself (``training_starts`` in its summary, docs/evaluation.md,
"Held-out starts"); this script answers it for results files written before, from their
per-episode successes (``episode_success``) and the recipe's stores, recorded again here
(a recording is deterministic: the same recipe step gives the same episode seeds; only
``dpkit experiment RECIPE --only STORE`` of the record/filter steps runs, no training).

    python benchmarks/heldout.py benchmarks/results/table-5.2-small*.json ... \
        --runs runs/heldout --out benchmarks/results/heldout_reanalysis.json

For every evaluated policy: its episodes on training starts, and the success on all
episodes and on the held-out rest (Wilson intervals), and the difference.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import yaml

from dpkit.data.store import EpisodeStore
from dpkit.seeding import episode_seed
from dpkit.stats import wilson_interval

ROOT = Path(__file__).resolve().parents[1]
STORE_KINDS = ("record", "filter")
RULE = ("on_training_starts: evaluation episodes whose seed is an episode seed of the policy's store as recorded "
        "again here; heldout: the episodes whose seed is no recording attempt's seed (so a start that a failed "
        "attempt, or a demonstration a filter dropped, had is not counted as held out). A recording repeated "
        "on another machine can differ in which attempts fail (table-5.5's demos: 400 of 414 attempts here, "
        "400 of 409 in the published run), so on_training_starts is close, not exact.")
LINKS = ("data", "teacher", "checkpoint", "policy", "student")


def recipe_of(experiment: str) -> Path:
    for path in sorted((ROOT / "experiments").glob("*.yaml")):
        if yaml.safe_load(path.read_text()).get("name") == experiment:
            return path
    raise SystemExit(f"no recipe in experiments/ is named {experiment!r}")


def recipe_steps(path: Path) -> dict[str, tuple[str, dict]]:
    out = {}
    for item in yaml.safe_load(path.read_text())["steps"]:
        kind, body = next(iter(item.items()))
        out[body.get("name", kind)] = (kind, body)
    return out


def store_of(step: str, steps: dict) -> list[str]:
    """The store steps ``step`` depends on, ancestors first (record before its filters)."""
    kind, body = steps[step]
    if kind in STORE_KINDS:
        parent = body.get("data")
        return (store_of(parent, steps) if kind == "filter" and parent in steps else []) + [step]
    for key in LINKS:
        if isinstance(body.get(key), str) and body[key] in steps:
            return store_of(body[key], steps)
    raise SystemExit(f"cannot follow step {step!r} to the store it was trained on")


def step_of(checkpoint: str, experiment: str, steps: dict) -> str:
    parts = Path(checkpoint).parts
    for i, part in enumerate(parts[:-1]):
        if re.match(rf"^{re.escape(experiment)}-", part) and parts[i + 1] in steps:
            return parts[i + 1]
    raise SystemExit(f"cannot tell which step of {experiment} wrote {checkpoint}")


def seeds_of(recipe: Path, size: str, store_steps: list[str], runs: Path, cache: dict) -> set[int]:
    """The episode seeds of the last of ``store_steps``, recording it (and its parents) when missing."""
    out = runs / recipe.stem
    for name in store_steps:
        path = out / f"{name}.zarr"
        if not path.exists():
            cmd = [sys.executable, "-m", "dpkit", "experiment", str(recipe), "--size", size, "--only", name,
                   "--out", str(out), "--progress", "false"]
            print("+", " ".join(cmd), flush=True)
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    key = (recipe.stem, store_steps[-1])
    if key not in cache:
        store = EpisodeStore.open(out / f"{store_steps[-1]}.zarr")
        attempted = {episode_seed(int(r["seed"]), int(r.get("first_attempt", 0)) + j)
                     for r in store.attrs.get("recordings", []) for j in range(int(r["attempts"]))}
        cache[key] = {"seeds": {s for s in store.episode_seeds() if s >= 0}, "attempted": attempted,
                      "episodes": store.n_episodes, "attempts": store.attrs.get("attempts")}
    return cache[key]


def rate(succ: int, n: int) -> dict:
    lo, hi = wilson_interval(succ, n) if n else (float("nan"), float("nan"))
    return {"episodes": n, "successes": succ, "success_rate": succ / n if n else None, "ci95": [lo, hi]}


def analyse(files: list[Path], runs: Path) -> dict:
    cache: dict = {}
    rows = []
    for f in files:
        doc = json.loads(f.read_text())
        recipe = recipe_of(doc["experiment"])
        steps = recipe_steps(recipe)
        for ev_name, ev in doc["evaluations"].items():
            ev_seeds = [episode_seed(int(ev["seed"]), i) for i in range(int(ev["episodes"]))]
            for p in ev["policies"]:
                outcome = p.get("episode_success")
                if not outcome:
                    continue
                step = step_of(p["checkpoint"], doc["experiment"], steps)
                stores = store_of(step, steps)
                found = seeds_of(recipe, doc["size"], stores, runs, cache)
                on = [i for i, s in enumerate(ev_seeds[:len(outcome)]) if s in found["seeds"]]
                # held out: no recording attempt started there (a failed attempt of this recording
                # may have been a kept demonstration in the original one: excluded as well)
                held = [c for c, s in zip(outcome, ev_seeds) if s not in found["attempted"]]
                all_ = rate(outcome.count("1"), len(outcome))
                rest = rate(held.count("1"), len(held))
                rows.append({"file": f.name, "evaluation": ev_name, "eval_seed": int(ev["seed"]),
                             "policy": p["name"], "store": stores[-1], "filtered": steps[stores[-1]][0] == "filter",
                             "on_training_starts": len(on),
                             "on_training_starts_successes": sum(outcome[i] == "1" for i in on),
                             "all": all_, "heldout": rest,
                             "difference_points": (100 * (all_["success_rate"] - rest["success_rate"])
                                                   if rest["episodes"] else None)})
    return {"rows": rows, "by_experiment": by_experiment(rows), "stores": stores_of(cache), "rule": RULE}


def by_experiment(rows: list[dict]) -> list[dict]:
    """Per experiment, over its rows (policy x evaluation x training seed): the mean within-row
    gap between the success on training starts and on held-out starts, and how far each
    published rate lies from its held-out rate (points; rows share policies and episodes, so
    these are descriptions, not independent samples)."""
    out = []
    # a filtered store kept chosen demonstrations (the smoothest, those outside a hole): its
    # training starts differ from the held-out ones by more than having been seen, so apart
    def group(r):
        return r["file"].split("-small")[0] + (" (filtered stores)" if r["filtered"] else "")
    for exp in dict.fromkeys(group(r) for r in rows):
        rs = [r for r in rows if group(r) == exp and r["heldout"]["episodes"] and r["on_training_starts"]]
        gaps = [100 * (r["on_training_starts_successes"] / r["on_training_starts"] - r["heldout"]["success_rate"])
                for r in rs]
        diffs = [r["difference_points"] for r in rs]
        out.append({"experiment": exp, "rows": len(rs), "files": len({r["file"] for r in rs}),
                    "on_training_starts_per_row": sorted({r["on_training_starts"] for r in rs}),
                    "heldout_per_row": sorted({r["heldout"]["episodes"] for r in rs}),
                    "on_minus_heldout_mean": sum(gaps) / len(gaps),
                    "rows_better_on_training_starts": sum(g > 0 for g in gaps),
                    "rows_better_heldout": sum(g < 0 for g in gaps),
                    "published_minus_heldout_mean": sum(diffs) / len(diffs),
                    "published_minus_heldout_min": min(diffs), "published_minus_heldout_max": max(diffs)})
    return out


def stores_of(cache: dict) -> dict:
    return {f"{k[0]}/{k[1]}": {kk: vv for kk, vv in v.items() if kk not in ("seeds", "attempted")}
            for k, v in cache.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", type=Path, help="dpkit experiment results files")
    ap.add_argument("--runs", type=Path, default=Path("runs/heldout"), help="where the stores are recorded again")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    res = analyse(args.results, args.runs)
    res["command"] = "python benchmarks/heldout.py " + " ".join(
        str(p.resolve().relative_to(ROOT) if p.resolve().is_relative_to(ROOT) else p) for p in args.results) + \
        f" --runs {args.runs} --out {args.out}"
    args.out.write_text(json.dumps(res, indent=1))
    for e in res["by_experiment"]:
        print(f"{e['experiment']:<20} {e['rows']:>3} rows: on training starts - held out "
              f"{e['on_minus_heldout_mean']:+.1f} points on average ({e['rows_better_on_training_starts']} rows "
              f"better on training starts, {e['rows_better_heldout']} held out); published - "
              f"held-out {e['published_minus_heldout_mean']:+.1f} points on average "
              f"[{e['published_minus_heldout_min']:+.1f}, {e['published_minus_heldout_max']:+.1f}]")
    for r in res["rows"]:
        h = r["heldout"]
        print(f"{r['file']:<36} {r['evaluation']:<18} {r['policy']:<28} on-train {r['on_training_starts']:>3}  "
              f"all {100 * r['all']['success_rate']:5.1f} %  held-out "
              + (f"{100 * h['success_rate']:5.1f} % (n {h['episodes']})" if h["episodes"] else "  none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
