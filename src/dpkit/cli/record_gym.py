"""dpkit record-gym --env-id ID [--env-module M] --expert module:callable|zero|random --episodes N --out DATA.zarr"""

from __future__ import annotations

from dpkit.record.generic import GymRecordConfig, record_gym

Config = GymRecordConfig
ALIASES = {"env_id": "gym.env_id", "env_module": "gym.env_module"}
USAGE = "--env-id ID [--env-module M] --expert module:callable|zero|random --out DATA.zarr [--episodes N] " \
        "[--seed S] [--keep-failed] [--gym.obs.KEY SOURCE ...] (docs/generic-envs.md)"


def run(cfg: GymRecordConfig) -> int:
    s = record_gym(cfg)
    lo, hi = s["ci95"]
    print(f"expert '{cfg.expert}' in {cfg.gym.env_id}: {s['successes']}/{s['attempts']} successful "
          f"({100 * s['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %) in {s['seconds']:.1f} s")
    print(f"store {s['store']}: {s['episodes_in_store']} episodes, {s['steps_in_store']} steps")
    return 0
