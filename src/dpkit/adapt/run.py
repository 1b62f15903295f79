"""``dpkit adapt``: wrap a trained policy into an adaptive one (a small checkpoint that
refers to its base policy and holds the fitted criticality estimator)."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from dpkit.adapt.adaptive import AdaptiveConfig, AdaptivePolicy
from dpkit.adapt.criticality import CriticalityEstimator
from dpkit.config import DpkitError, from_dict, save_config
from dpkit.data.store import EpisodeStore
from dpkit.outputs import prepare_output
from dpkit.policy.base import Policy
from dpkit.policy.checkpoint import POLICY_SCHEMA, read_meta, resolve, write_dir_atomically


@dataclass
class AdaptConfig:
    """Make an adaptive-inference policy from a trained one."""

    policy: str = ""
    out: str = ""
    data: str = ""              # default: the policy's training store
    prober: str = ""            # confidence: the policy drawing cheap samples (default: the base)
    adaptive: AdaptiveConfig = field(default_factory=AdaptiveConfig)
    overwrite: bool = False     # replace an earlier adapt output in --out (only one dpkit wrote)

    def validate(self) -> None:
        if not self.policy or not self.out:
            raise DpkitError("adapt needs a policy checkpoint and --out DIR")
        if self.adaptive.source not in ("coverage", "confidence"):
            raise DpkitError("adaptive.source must be coverage or confidence")
        if not 1 <= self.adaptive.base_steps <= self.adaptive.max_steps:
            raise DpkitError("need 1 <= base_steps <= max_steps")
        if not 0 < self.adaptive.min_speed <= 1:
            raise DpkitError("min_speed must be in (0, 1]")
        if self.adaptive.probes < 1 or self.adaptive.probe_steps < 1 or not self.adaptive.disagreement_scale > 0:
            raise DpkitError("adaptive.probes, probe_steps and disagreement_scale must be positive")


def make_adaptive(cfg: AdaptConfig) -> dict:
    cfg.validate()
    base = resolve(cfg.policy)
    meta = read_meta(base)
    out = Path(cfg.out) / "policy"
    files = {}
    fit_seconds = None
    if cfg.adaptive.source == "coverage":
        data = cfg.data or (meta.get("dataset") or {}).get("path")
        if not data or not Path(data).exists():
            raise DpkitError(f"training store not found ({data}); pass --data")
        t = time.perf_counter()
        est = CriticalityEstimator.fit(EpisodeStore.open(data))
        fit_seconds = time.perf_counter() - t
    new_meta = {k: v for k, v in meta.items() if k not in ("format", "schema_version")}
    new_meta.update({"kind": "adaptive", "base": str(base), "prober": str(resolve(cfg.prober)) if cfg.prober else "",
                     "adaptive": asdict(cfg.adaptive)})
    files["policy.json"] = {"format": "dpkit-policy", "schema_version": POLICY_SCHEMA, **new_meta}
    prepare_output(cfg.out, "adapt", cfg.overwrite, inputs=[cfg.policy, cfg.data, cfg.prober])
    write_dir_atomically(out, files)
    if cfg.adaptive.source == "coverage":
        est.save(out)
    save_config(cfg, Path(cfg.out) / "adapt_config.yaml")
    return {"out": str(out), "fit_seconds": fit_seconds}


def load_adaptive(path: Path, meta: dict, base: Policy, prober: Policy | None = None) -> AdaptivePolicy:
    """The adaptive policy saved at ``path`` around already-loaded ``base`` (and
    ``prober``) policies: :func:`dpkit.factory.load_policy` loads them first."""
    acfg = from_dict(AdaptiveConfig, meta["adaptive"])
    est = CriticalityEstimator.load(path) if acfg.source == "coverage" else None
    pol = AdaptivePolicy(base, acfg, estimator=est, prober=prober)
    pol.meta = dict(meta)
    return pol
