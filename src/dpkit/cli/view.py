"""dpkit view STORE [--episode I | --worst_by SCORE] --out FILE.mp4

Replays one recorded demonstration in the push-cube env to an H.264 video (and a
poster PNG beside it), its data-quality scores on every frame
(:func:`dpkit.eval.view.view_episode` says how it replays)."""

from __future__ import annotations

from dpkit.eval.view import ViewConfig, view_episode

Config = ViewConfig
POSITIONAL = "store"
USAGE = ("DATA.zarr --out FILE.mp4 [--episode I | --worst_by smoothness|coverage|diversity|error_handling] "
         "[--replay auto|actions|poses] [--size 256] [--every 1]")


def run(cfg: ViewConfig) -> int:
    r = view_episode(cfg)
    err = r["max_replay_error_m"]
    how = f"replayed by its actions (max {1000 * err:.1f} mm off the recording)" if r["replay"] == "actions" \
        else "its recorded poses set directly"
    scores = ", ".join(f"{k} {v:.1f}" for k, v in r["scores"].items())
    print(f"episode {r['episode']}: {how}; {r['frames']} frames to {r['video']} (poster {r['poster']})"
          + (f"; scores: {scores}" if scores else ""))
    return 0
