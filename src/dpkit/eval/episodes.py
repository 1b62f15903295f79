"""Reading an evaluation's per-episode records (``episodes.jsonl``)."""

from __future__ import annotations

import json
from pathlib import Path


def read_episodes(path: Path) -> list[dict]:
    """The records of an evaluation's ``episodes.jsonl`` (none if it is missing); a line
    cut by a crash ends the list: it and whatever follows are dropped."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            break
    return out


def episode_successes(path: Path) -> dict[tuple[int, int], bool]:
    """(episode index, episode seed) -> success of an ``episodes.jsonl``: the key of
    paired comparisons, so evaluations with another ``--seed`` share no episode."""
    return {(int(e["episode"]), int(e["seed"])): bool(e["success"]) for e in read_episodes(path)}
