"""Several training seeds of one policy: finding the runs, naming them, and the spread
of their success rates (docs/generalisation.md).

``dpkit train --seeds 0,1,2 --out OUT`` writes ``OUT/seed-0/``, ``OUT/seed-1/``, ...
Giving ``OUT`` to ``dpkit eval`` evaluates every seed; each entry is named
``<OUT's name>-seed-<s>``. A *seed group* is every evaluated policy whose name
differs only in a ``seed-<s>`` token (between ``-``, ``_``, ``.``, ``/`` or the name's
ends), so explicit ``--names`` such as ``rgb-seed-0,rgb-seed-1`` group as well.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from dpkit.stats import wilson_interval

SEED_DIR = re.compile(r"^seed-(\d+)$")
SEED_TOKEN = re.compile(r"(^|[-_./])seed-(\d+)(?=$|[-_./ (@])")


def seed_runs(path: Path) -> list[Path]:
    """The ``seed-<s>/`` training runs in ``path`` (by seed), or [] when it holds none."""
    if not path.is_dir() or (path / "policy.json").is_file() or (path / "policy" / "policy.json").is_file():
        return []
    runs = [(int(m.group(1)), d) for d in path.iterdir()
            if d.is_dir() and (m := SEED_DIR.match(d.name)) and (d / "policy" / "policy.json").is_file()]
    return [d for _, d in sorted(runs)]


def expand(checkpoints: list[str]) -> list[str]:
    """Checkpoints with every multi-seed training dir replaced by its seed runs
    (``OUT@K`` becomes ``OUT/seed-<s>@K``)."""
    out = []
    for ckpt in checkpoints:
        head, at, tail = ckpt.rpartition("@")
        path, suffix = (head, f"@{tail}") if at and tail.isdigit() and not Path(ckpt).exists() else (ckpt, "")
        runs = seed_runs(Path(path))
        out.extend([f"{run}{suffix}" for run in runs] if runs else [ckpt])
    return out


def stem(policy_dir: Path) -> str:
    """The default name of a policy directory: its run's name; ``<run>-seed-<s>`` for one
    seed of a multi-seed run."""
    run = policy_dir.parent if policy_dir.name == "policy" else policy_dir
    if SEED_DIR.match(run.name) and run.parent.name:
        return f"{run.parent.name}-{run.name}"
    return run.name


def split_name(name: str) -> tuple[str, int] | None:
    """(group name, seed) of a policy name with a ``seed-<s>`` token, else None."""
    m = SEED_TOKEN.search(name)
    if not m:
        return None
    rest = (name[:m.start()] + name[m.end():]).strip("-_./ ") or "policy"
    return rest, int(m.group(2))


def _t975(dof: int) -> float:
    try:
        from scipy.stats import t
        return float(t.ppf(0.975, dof))
    except ImportError:              # pragma: no cover - scipy is a dependency
        return 1.96


def spread(policies: list[dict]) -> dict:
    """Mean and spread of the success rates of one group (one policy per seed)."""
    rates = [float(p["success_rate"]) for p in policies]
    n = len(rates)
    mean = sum(rates) / n
    std = math.sqrt(sum((r - mean) ** 2 for r in rates) / (n - 1)) if n > 1 else 0.0
    half = _t975(n - 1) * std / math.sqrt(n) if n > 1 else float("nan")
    succ = sum(int(p["successes"]) for p in policies)
    eps = sum(int(p["episodes"]) for p in policies)
    return {"n": n, "success_mean": mean, "success_std": std, "success_min": min(rates),
            "success_max": max(rates), "seed_ci95": [max(0.0, mean - half), min(1.0, mean + half)],
            "successes": succ, "episodes": eps, "pooled_ci95": list(wilson_interval(succ, eps))}


def seed_groups(policies: list[dict]) -> list[dict]:
    """One entry per group of at least two seeds, in the order groups first appear.

    ``seed_ci95`` is a t interval of the mean over seeds (what another training seed
    would give); ``pooled_ci95`` is the Wilson interval of all episodes together,
    which ignores the spread between seeds and so is narrower."""
    groups: dict[str, list[tuple[int, dict]]] = {}
    for p in policies:
        split = split_name(str(p.get("name", "")))
        if split:
            groups.setdefault(split[0], []).append((split[1], p))
    out = []
    for name, members in groups.items():
        if len(members) < 2:
            continue
        members.sort(key=lambda m: m[0])
        out.append({"name": name, "seeds": [s for s, _ in members], "members": [p["name"] for _, p in members],
                    **spread([p for _, p in members])})
    return out


__all__ = ["seed_runs", "expand", "stem", "split_name", "spread", "seed_groups"]
