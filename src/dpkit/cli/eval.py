"""dpkit eval CKPT [CKPT...] --episodes N --steps K[,K...] --env push|time-critical --workers W --seed S --out DIR

Any gymnasium env: --env-id ID [--env-module M] and the gym.* mapping (docs/generic-envs.md).
A policy server (dpkit serve) in place of or beside checkpoints: --remote HOST:PORT, repeatable
(docs/policy-server.md)."""

from __future__ import annotations

from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate

Config = EvalConfig
POSITIONAL = "checkpoints"
ALIASES = {"env": "variant", "env_id": "gym.env_id", "env_module": "gym.env_module"}
USAGE = "CKPT [CKPT...] | --remote HOST:PORT [--remote HOST:PORT ...] --out DIR [--episodes N] " \
        "[--steps K[,K...]] [--sampler NAME] [--env push|time-critical] " \
        "[--workers W] [--group G] [--seed S] [--vary SET|KEY=VALUE[,...]] " \
        "[--env-id GYM_ID [--env-module M] [--gym.obs.KEY SOURCE ...]]"


def _num(x, width: int, digits: int = 1) -> str:
    """A number of summary.json (null where it had none, e.g. no calls) right-aligned."""
    return f"{x:{width}.{digits}f}" if isinstance(x, (int, float)) else f"{'-':>{width}}"


def run(cfg: EvalConfig) -> int:
    summary = evaluate(cfg)
    print(f"{'policy':<28} {'success':>8} {'95% CI':>15} {'latency ms':>11} {'p95':>7} {'steps':>6}")
    for p in summary["policies"]:
        lo, hi = p["ci95"]
        lat = p["latency_ms"]
        print(f"{p['name']:<28} {100 * p['success_rate']:7.1f}% [{100 * lo:5.1f},{100 * hi:5.1f}] "
              f"{_num(lat['mean'], 11)} {_num(lat['p95'], 7)} {_num(p['trajectory_steps'], 6, 0)}")
    for g in summary.get("seed_groups", []):
        lo, hi = g["seed_ci95"]
        print(f"{g['name']:<28} {100 * g['success_mean']:7.1f}% ± {100 * g['success_std']:.1f} over "
              f"{g['n']} seeds (range {100 * g['success_min']:.1f}-{100 * g['success_max']:.1f}, "
              f"95% CI of the mean {100 * lo:.1f}-{100 * hi:.1f})")
    print(f"results in {cfg.out}/summary.json")
    return 0
