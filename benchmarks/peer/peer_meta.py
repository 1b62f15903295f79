"""What an exported dataset's ``meta/peer.json`` says about the policy's inputs (no torch,
no LeRobot: read by the server in LeRobot's venv and by the timing scripts in dpkit's)."""

import json
from pathlib import Path

PUSH_CUBE_SHAPES = {"ee_pos": [2], "cube_pose": [3]}    # the push-cube protocol keys and sizes


def read_peer(dataset) -> dict:
    return json.loads((Path(dataset) / "meta" / "peer.json").read_text())


def is_gym(peer: dict) -> bool:
    """A ``dpkit record-gym`` store (its own keys) rather than a push-cube one."""
    return "gym" in peer["meta"]


def image_shapes(peer: dict) -> dict[str, list[int]]:
    """The camera keys of an image policy's dataset (``export_store.py --rgb``) and their H, W, 3."""
    return dict(peer.get("image_shapes") or {})


def obs_shapes(peer: dict) -> dict[str, list[int]]:
    """Per protocol key, one observation step's shape."""
    if is_gym(peer):
        return peer["obs_shapes"]
    if image_shapes(peer):
        return {"ee_pos": PUSH_CUBE_SHAPES["ee_pos"], **image_shapes(peer)}
    return dict(PUSH_CUBE_SHAPES)
