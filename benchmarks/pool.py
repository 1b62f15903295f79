"""Pool several evaluations of one policy over distinct seeded episodes.

    python benchmarks/pool.py RUN_A/POLICY RUN_B/POLICY [...] [--out FILE.json]

Each argument is a policy folder of a `dpkit eval` run (the one that holds
`episodes.jsonl`), e.g. the same checkpoint evaluated with `--seed 0` and `--seed 1`.
Prints the pooled success rate with its Wilson 95 % interval, and how the failures
failed: how many ran out the step limit, how many ended within 5 cm of the target, the
median final distance, and how many cubes ended below the start region (pushed back
towards the robot). An episode that appears in two of the evaluations is an error: a
200-episode run is the first 200 episodes of a 500-episode run with the same seed, and
counting them twice would narrow the interval without new evidence.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from dpkit.envs.config import PushCubeConfig
from dpkit.eval.episodes import read_episodes
from dpkit.stats import wilson_interval

NEAR_M = 0.05


def load(folder: Path) -> tuple[list[dict], int, float]:
    """The episodes of one evaluation, its step limit and the low end of its start region in x."""
    path = folder / "episodes.jsonl"
    if not path.is_file():
        sys.exit(f"error: {path} not found (give a policy folder of a dpkit eval run)")
    env = PushCubeConfig()
    max_steps, start_x0 = env.max_steps, env.start_x[0]
    cfg_path = folder.parent / "eval_config.yaml"
    if cfg_path.is_file():
        over = (yaml.safe_load(cfg_path.read_text()) or {}).get("env_overrides") or {}
        max_steps = int(over.get("max_steps", max_steps))
        start_x0 = float(over.get("start_x", [start_x0])[0])
    return read_episodes(path), max_steps, start_x0


def pool(evaluations: list[tuple[str, list[dict], int, float]]) -> dict:
    """Pooled counts over evaluations given as (name, episodes, step limit, start-region x low)."""
    seen: dict[tuple[int, int], str] = {}
    successes, failures = 0, []
    for name, episodes, max_steps, start_x0 in evaluations:
        for e in episodes:
            key = (int(e["episode"]), int(e["seed"]))
            if key in seen:
                raise ValueError(f"episode {key[0]} (seed {key[1]}) is in both {seen[key]} and {name}: "
                                 "pool evaluations of distinct episodes only")
            seen[key] = name
            if e["success"]:
                successes += 1
            else:
                failures.append((e, max_steps, start_x0))
    n = len(seen)
    if n == 0:
        raise ValueError("no episodes to pool")
    lo, hi = wilson_interval(successes, n)
    dist = np.array([float(e["final_dist"]) for e, _, _ in failures])
    f = len(failures)
    return {
        "episodes": n, "successes": successes, "success_rate": successes / n, "ci95": [lo, hi],
        "per_evaluation": {name: len(ep) for name, ep, _, _ in evaluations},
        "failures": f,
        "failures_ran_out_of_steps": sum(1 for e, m, _ in failures if int(e["steps"]) >= m),
        "failures_crashed": sum(1 for e, _, _ in failures if e.get("crashed")),
        "failures_within_5cm": float(np.mean(dist < NEAR_M)) if f else None,
        "failures_median_final_dist_m": float(np.median(dist)) if f else None,
        "failures_end_below_start_region": (float(np.mean([float(e["end"][0]) < x0 for e, _, x0 in failures]))
                                            if f else None),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", type=Path, nargs="+")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    evaluations = [(str(folder), *load(folder)) for folder in args.folders]
    try:
        r = pool(evaluations)
    except ValueError as e:
        sys.exit(f"error: {e}")
    r = {"evaluations": [str(f) for f in args.folders], **r}
    lo, hi = r["ci95"]
    print(f"pooled: {r['successes']}/{r['episodes']} = {100 * r['success_rate']:.1f} % "
          f"[{100 * lo:.1f}, {100 * hi:.1f}]  ({', '.join(f'{k}: {v}' for k, v in r['per_evaluation'].items())})")
    if r["failures"]:
        print(f"failures: {r['failures']}; ran out of steps {r['failures_ran_out_of_steps']}, "
              f"crashed {r['failures_crashed']}; within 5 cm {100 * r['failures_within_5cm']:.1f} %, "
              f"median final distance {100 * r['failures_median_final_dist_m']:.1f} cm, "
              f"ended below the start region {100 * r['failures_end_below_start_region']:.1f} %")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
