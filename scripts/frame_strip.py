"""A rollout video as one picture: evenly spaced frames side by side (the README's figure).

    python scripts/frame_strip.py VIDEO.mp4 [--out docs/figures/rollout-strip.png]
                                  [--frames 6] [--height PIXELS]

VIDEO is an episode video of ``dpkit eval --videos N`` (``OUT/<policy>/videos/
episode-XXXX.mp4``) or of ``dpkit view``. The frames are picked evenly from the first to the
last (which carries the outcome), decoded with PyAV and tiled with PIL, at the video's
size or scaled to ``--height`` pixels; six 256-pixel frames made the README's 86 KB PNG.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np


def pick(n_frames: int, n: int) -> list[int]:
    """``n`` frame indices spread evenly from the first to the last (all of them if fewer)."""
    if n_frames <= n:
        return list(range(n_frames))
    return [int(round(i)) for i in np.linspace(0, n_frames - 1, n)]


def strip(frames: list[np.ndarray], n: int, height: int = 0, gap: int = 4):
    """The picked frames in a row, ``gap`` white pixels apart (a PIL image); ``height``
    0 keeps the frames' size."""
    from PIL import Image
    tiles = []
    for i in pick(len(frames), n):
        im = Image.fromarray(frames[i])
        if height and height != im.height:
            im = im.resize((round(im.width * height / im.height), height), Image.LANCZOS)
        tiles.append(im)
    height = tiles[0].height
    out = Image.new("RGB", (sum(t.width for t in tiles) + gap * (len(tiles) - 1), height), "white")
    x = 0
    for t in tiles:
        out.paste(t, (x, 0))
        x += t.width + gap
    return out


def main(argv: list[str] | None = None) -> Path:
    from dpkit.eval.video import read_frames

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("video", type=Path)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/rollout-strip.png"))
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--height", type=int, default=0, help="pixels; 0 (default): the video's")
    args = ap.parse_args(argv)
    if args.frames < 1 or (args.height and args.height < 16):
        ap.error("--frames must be at least 1 and --height 0 or at least 16")
    frames = read_frames(args.video)
    if not frames:
        ap.error(f"{args.video}: no video frames")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    strip(frames, args.frames, args.height).save(args.out, optimize=True)
    print(f"{args.out}: {min(args.frames, len(frames))} of {len(frames)} frames, "
          f"{args.out.stat().st_size // 1024} KB")
    return args.out


if __name__ == "__main__":
    main()
