"""dpkit experiment RECIPE.yaml [--size small|full] [--out DIR]"""

from __future__ import annotations

from dpkit.experiment import ExperimentConfig, run_experiment

Config = ExperimentConfig
POSITIONAL = "recipe"
USAGE = ("experiments/RECIPE.yaml [--size small|full] [--out DIR] [--only STEP | --until STEP] [--dry-run] "
         "[--publish benchmarks/results]")


def run(cfg: ExperimentConfig) -> int:
    log = run_experiment(cfg)
    if log.get("dry_run"):
        print(f"\nexperiment {log['experiment']} [{log['size']}]: {len(log['steps'])} steps checked, nothing run")
        return 0
    total = sum(s["seconds"] for s in log["steps"])
    print(f"\nexperiment {log['experiment']} [{log['size']}] done in {total / 60:.1f} min")
    for s in log["steps"]:
        took = "(existing)" if s["skipped"] else f"{s['seconds']:.0f} s"
        print(f"  {s['kind']:<8} {s['name']:<14} {took:>10}  {s['output']}")
    return 0
