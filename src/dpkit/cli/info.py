"""dpkit info DATA [--json] [--verify]"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.store import EpisodeStore

USAGE = "DATA.zarr [--json] [--verify]"
POSITIONAL = "data"


@dataclass
class Config:
    """Describe an episode store."""

    data: str = ""
    json: bool = False
    verify: bool = False

    def validate(self) -> None:
        if not self.data:
            raise DpkitError("info needs a store path")


def describe(store: EpisodeStore) -> dict:
    lengths = store.lengths()
    arrays = {k: {"shape": list(store.array(k).shape[1:]), "dtype": str(store.array(k).dtype)}
              for k in store.keys}
    attrs = store.attrs
    out = {"path": str(store.path), "schema_version": attrs.get("schema_version"),
           "episodes": store.n_episodes, "steps": store.n_steps,
           "episode_length": {"mean": float(lengths.mean()) if len(lengths) else 0.0,
                              "min": int(lengths.min()) if len(lengths) else 0,
                              "max": int(lengths.max()) if len(lengths) else 0},
           "keys": arrays, "meta": store.meta_keys, "action_mode": attrs.get("action_mode"),
           "attempts": attrs.get("attempts"), "recordings": attrs.get("recordings", []),
           "vary": list((attrs.get("env_config") or {}).get("vary") or [])}
    if "strategy" in store.meta_keys and store.n_episodes:
        names = attrs.get("strategy_names", [])
        codes = store.meta("strategy").astype(int)
        out["strategies"] = {names[c] if c < len(names) else str(c): int(n)
                             for c, n in zip(*np.unique(codes, return_counts=True))}
    return out


def run(cfg: Config) -> int:
    store = EpisodeStore.open(cfg.data, verify=cfg.verify)
    info = describe(store)
    if cfg.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['path']}: {info['episodes']} episodes, {info['steps']} steps "
          f"(length mean {info['episode_length']['mean']:.1f}, min {info['episode_length']['min']}, "
          f"max {info['episode_length']['max']}); schema v{info['schema_version']}, "
          f"actions '{info['action_mode']}'")
    for key, spec in info["keys"].items():
        print(f"  data/{key:<12} {tuple(spec['shape'])} {spec['dtype']}")
    if info["vary"]:
        print("  variations per episode: " + ",".join(info["vary"]))
    if "strategies" in info:
        print("  strategies: " + ", ".join(f"{k} {v}" for k, v in info["strategies"].items()))
    for rec in info["recordings"]:
        print(f"  recorded: expert {rec['expert']}, seed {rec['seed']}, {rec['successes']}/{rec['attempts']} "
              f"successful, {rec['kept']} kept")
    if cfg.verify:
        print("  checksums: all episodes verified")
    return 0
