"""What a camera policy sees under a variation: first frames of seeded episodes.

    python scripts/vary_frames.py [--sets none,colour-shift,lighting] [--episodes 4]
                                  [--seed 1] [--out docs/figures/vary-frames.png]

One row per variation set, one RGB + segmentation pair per episode. Episode i has the
evaluation's seed (dpkit.seeding.episode_seed(seed, i)), so with --seed 1 the
frames are the first observations of `dpkit eval --seed 1 [--vary SET]`: the cube starts
in the same place in every row and only the drawn appearance differs.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dpkit.envs import PushCubeConfig  # noqa: E402
from dpkit.envs.push_cube import PushCubeEnv  # noqa: E402
from dpkit.seeding import episode_seed  # noqa: E402


def first_frames(vary: tuple[str, ...], seeds: list[int]):
    env = PushCubeEnv(PushCubeConfig(obs=("state", "rgb", "seg"), vary=vary))
    try:
        out = []
        for s in seeds:
            obs, _ = env.reset(seed=s)
            out.append((obs["rgb"], obs["seg"]))
        return out
    finally:
        env.close()


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="none,colour-shift,lighting")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("docs/figures/vary-frames.png"))
    args = ap.parse_args(argv)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    seeds = [episode_seed(args.seed, i) for i in range(args.episodes)]
    fig, axes = plt.subplots(len(sets), 2 * args.episodes, squeeze=False,
                             figsize=(1.6 * 2 * args.episodes, 1.75 * len(sets)))
    for r, name in enumerate(sets):
        vary = () if name == "none" else (name,)
        for e, (rgb, seg) in enumerate(first_frames(vary, seeds)):
            for c, (img, kind) in enumerate(((rgb, "RGB"), (seg, "seg"))):
                ax = axes[r, 2 * e + c]
                ax.imshow(img)
                ax.set_xticks([])
                ax.set_yticks([])
                if r == 0:
                    ax.set_title(f"ep {e} {kind}", fontsize=8)
                if e == 0 and c == 0:
                    ax.set_ylabel("plain" if name == "none" else name, fontsize=9)
    fig.suptitle(f"First observation of evaluation episodes (seed {args.seed}), 96×96", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
