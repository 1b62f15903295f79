"""dpkit import SRC --out DATA.zarr [--format auto|npz|lerobot] [--lowdim K,...] [--images K,...] [--action K]"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dpkit.config import DpkitError

POSITIONAL = "src"
USAGE = "SRC --out DATA.zarr [--format auto|npz|lerobot] [--lowdim KEY,...] [--images KEY,...] " \
        "[--action KEY] [--overwrite]"
FORMATS = ("auto", "npz", "lerobot")


@dataclass
class Config:
    """Import episodes from a folder of per-episode .npz files or a local LeRobot dataset."""

    src: str = ""
    out: str = ""
    format: str = "auto"             # auto: LeRobot when SRC/meta/info.json exists, else npz
    lowdim: tuple[str, ...] = ()     # declared low-dim observation keys; empty: guessed
    images: tuple[str, ...] = ()     # declared image keys; empty: guessed
    action: str = ""                 # the action key; empty: 'action'
    overwrite: bool = False

    def validate(self) -> None:
        if not self.src:
            raise DpkitError("import needs a source folder")
        if not self.out:
            raise DpkitError("import needs --out DATA.zarr")
        if self.format not in FORMATS:
            raise DpkitError(f"unknown format '{self.format}' (known: {', '.join(FORMATS)})")
        if not Path(self.src).is_dir():
            raise DpkitError(f"source folder not found: {self.src}")


def run(cfg: Config) -> int:
    fmt = cfg.format
    if fmt == "auto":
        fmt = "lerobot" if (Path(cfg.src) / "meta" / "info.json").is_file() else "npz"
    from dpkit.outputs import check_output
    check_output(cfg.out, "store", cfg.overwrite, inputs=[cfg.src])    # before any source is read
    args = dict(lowdim=cfg.lowdim, images=cfg.images, action=cfg.action, overwrite=cfg.overwrite)
    if fmt == "lerobot":
        from dpkit.data.lerobot import import_lerobot
        store = import_lerobot(cfg.src, cfg.out, **args)
    else:
        from dpkit.data.io import import_npz
        store = import_npz(cfg.src, cfg.out, **args)
    from dpkit.data.io import store_keys
    declared, action = store_keys(store)
    print(f"imported {store.n_episodes} episodes, {store.n_steps} steps ({fmt}) into {store.path}")
    print(f"  observations: low-dim {', '.join(declared['lowdim']) or '(none)'}; "
          f"images {', '.join(declared['image']) or '(none)'}; action {action or '(none)'}")
    return 0
