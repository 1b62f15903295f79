"""dpkit export DATA.zarr --format npz|lerobot --out DIR"""

from __future__ import annotations

from dataclasses import dataclass

from dpkit.config import DpkitError

POSITIONAL = "data"
USAGE = "DATA.zarr --format npz|lerobot --out DIR [--fps F] [--task TEXT] [--video] [--exclude KEY,...] [--overwrite]"
FORMATS = ("npz", "lerobot")


@dataclass
class Config:
    """Export a store to a folder of per-episode .npz files or a LeRobot dataset."""

    data: str = ""
    out: str = ""
    format: str = ""
    fps: float = 0.0                 # LeRobot: frames per second; 0: the store's (else 10)
    task: str = ""                   # LeRobot: the task text of every episode; empty: the store's
    video: bool = False              # LeRobot: images as videos (needs an AV1 encoder) instead of PNGs
    exclude: tuple[str, ...] = ()   # store keys left out
    overwrite: bool = False

    def validate(self) -> None:
        if not self.data:
            raise DpkitError("export needs a store path")
        if not self.out:
            raise DpkitError("export needs --out DIR")
        if self.format not in FORMATS:
            raise DpkitError(f"export needs --format {' or '.join(FORMATS)}"
                             + (f" (got '{self.format}')" if self.format else ""))
        if not 0 <= self.fps < float("inf"):
            raise DpkitError(f"--fps must be 0 (the store's) or a positive number, got {self.fps}")


def run(cfg: Config) -> int:
    from dpkit.outputs import check_output, write_marker
    check_output(cfg.out, "export", cfg.overwrite, inputs=[cfg.data])  # before anything is removed
    if cfg.format == "lerobot":
        from dpkit.data.lerobot import export_lerobot
        out = export_lerobot(cfg.data, cfg.out, fps=cfg.fps, task=cfg.task, video=cfg.video,
                             overwrite=cfg.overwrite, exclude=cfg.exclude)
        write_marker(out, "export")
    else:
        from dpkit.data.io import export_npz
        out = export_npz(cfg.data, cfg.out, overwrite=cfg.overwrite, exclude=cfg.exclude)
    print(f"exported {cfg.data} to {out} ({cfg.format})")
    return 0
