"""Evaluation episodes that start where one of the policy's demonstrations started.

A recording and an evaluation run with the same ``--seed`` draw the same episode seeds
(:func:`dpkit.seeding.episode_seed`), hence the same starts: ``dpkit record --seed 0``
followed by ``dpkit eval --seed 0`` evaluates the first episodes on the very starts the
policy was trained on. This module finds those episodes — from the episode seeds a
training writes into ``policy.json`` (``dataset.episode_seeds``) or, for an older
checkpoint, from its store when it is still where it was and unchanged — so that the
summary reports them and the success on the other, held-out episodes beside the total.
"""

from __future__ import annotations

from pathlib import Path

from dpkit.stats import wilson_interval


def training_seeds(meta: dict) -> tuple[set[int] | None, str]:
    """(episode seeds of the policy's store, where they came from); (None, why) when unknown.

    Every episode of the store counts (the validation episodes too): a start the
    policy's data holds a demonstration of is not a held-out start. A store that keeps
    no seeds (an imported one; -1 marks an episode without) gives unknown, wherever
    the seeds were read from."""
    ds = meta.get("dataset") or {}
    if isinstance(ds.get("episode_seeds"), list):
        seeds, source = [int(s) for s in ds["episode_seeds"]], "policy.json"
    else:
        path = ds.get("path")
        if not path or not Path(path).exists():
            return None, "no episode seeds in policy.json and its store is not found"
        try:
            from dpkit.data.store import EpisodeStore
            from dpkit.policy.dataset import fingerprint
            store = EpisodeStore.open(path)
            if ds.get("fingerprint") and fingerprint(store) != ds["fingerprint"]:
                return None, f"the store {path} changed since the training"
            seeds, source = store.episode_seeds(), "store"
        except Exception as exc:            # an unreadable store: report unknown, never fail the evaluation
            return None, f"cannot read the store {path}: {type(exc).__name__}"
    kept = {s for s in seeds if s >= 0}
    if not kept:
        return None, "the policy's store keeps no episode seeds"
    return kept, source


def heldout_summary(records: list[dict], meta: dict) -> dict:
    """How many of ``records`` (episodes with ``seed`` and ``success``) start on a
    demonstration's start, and the success rate with its Wilson interval on the rest."""
    seeds, source = training_seeds(meta)
    if seeds is None:
        return {"known": False, "why": source}
    seen = [r for r in records if int(r["seed"]) in seeds]
    rest = [r for r in records if int(r["seed"]) not in seeds]
    succ = sum(bool(r["success"]) for r in rest)
    lo, hi = wilson_interval(succ, len(rest)) if rest else (float("nan"), float("nan"))
    return {"known": True, "source": source, "on_training_starts": len(seen),
            "on_training_starts_successes": sum(bool(r["success"]) for r in seen),
            "heldout_episodes": len(rest), "heldout_successes": succ,
            "heldout_success_rate": succ / len(rest) if rest else float("nan"), "heldout_ci95": [lo, hi]}


def warning(name: str, seed: int, summary: dict) -> str | None:
    """One line when some episodes start on training starts, else None."""
    n = summary.get("on_training_starts", 0)
    if not n:
        return None
    total = n + summary["heldout_episodes"]
    rate = summary["heldout_success_rate"]
    rest = (f"success on the other {summary['heldout_episodes']}: {100 * rate:.1f} %"
            if summary["heldout_episodes"] else "none is held out")
    return (f"warning: {name}: {n} of the {total} episodes (evaluation --seed {seed}) start where a demonstration "
            f"of the policy's store started; {rest}. Evaluate on unseen starts with another --seed "
            f"than the recording's (docs/evaluation.md, 'Held-out starts')")


__all__ = ["training_seeds", "heldout_summary", "warning"]
