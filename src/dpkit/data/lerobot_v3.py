"""LeRobotDataset folders without the ``lerobot`` library: parquet through pyarrow, video through PyAV.

``lerobot`` pins an older torch than the CPU build dpkit runs on, and the standalone
``lerobot-dataset`` package fails to import beside it, so dpkit reads and writes the format
itself. The layout is the one LeRobot 0.6.1 writes (``tests/data/lerobot_v3_tiny`` was
written by LeRobot; the tests compare dpkit's own output against it, and
``benchmarks/lerobot_interop/check_export.py`` loads dpkit's output with LeRobot):

- ``meta/info.json``: ``codebase_version`` v3.0, fps, features (dtype, shape, names; video
  features carry an ``info`` block), path templates, totals, splits;
- ``meta/tasks.parquet``: ``task_index`` and ``task`` (pandas index ``task``);
- ``meta/episodes/chunk-CCC/file-FFF.parquet``: one row per episode (length, global index
  range, data file, per-camera video file and time span, per-episode ``stats/...``);
- ``meta/stats.json``: min/max/mean/std/count/q01..q99 per feature (images per channel, in [0, 1]);
- ``data/chunk-CCC/file-FFF.parquet``: one row per frame; vectors as fixed-size lists,
  shape-(1,) features as scalars, PNG images as ``{bytes, path}``, plus ``timestamp``,
  ``frame_index``, ``episode_index``, ``index``, ``task_index``;
- ``videos/KEY/chunk-CCC/file-FFF.mp4``: the episodes of a camera one after another.

Folders of the older v2.x layout are refused with a pointer to LeRobot's converter, as LeRobot
0.6.1 itself does.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
BOOKKEEPING = {"timestamp": "float32", "frame_index": "int64", "episode_index": "int64",
               "index": "int64", "task_index": "int64"}
CHUNKS_SIZE = 1000
DATA_FILE_MB = 100
VIDEO_FILE_MB = 200
QUANTILES = (1, 10, 50, 90, 99)
NUMERIC = ("float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8", "uint16",
           "uint32", "uint64", "bool")
VIDEO_CODEC = {"name": "libx264", "info": "h264", "crf": 18, "g": 2}   # web- and LeRobot-decodable


def _arrow():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:                  # a core dependency; only a broken install lacks it
        raise DpkitError(f"LeRobot datasets need pyarrow (pip install pyarrow): {exc}") from None
    return pa, pq


def read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as exc:
        raise DpkitError(f"{path}: cannot read it as JSON ({type(exc).__name__})") from None


def _parquet(path: Path):
    _, pq = _arrow()
    if not path.is_file():
        raise DpkitError(f"{path}: missing (the dataset's metadata names it)")
    try:
        return pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several kinds for a damaged file
        raise DpkitError(f"{path}: not a readable parquet file ({type(exc).__name__})") from None


def _check_feature(name: str, feature, where: str) -> tuple[str, tuple[int, ...]]:
    if not isinstance(feature, dict) or not isinstance(feature.get("dtype"), str):
        raise DpkitError(f"{where}: feature '{name}' has no dtype")
    shape = feature.get("shape")
    if not isinstance(shape, (list, tuple)) or not all(isinstance(s, int) and 0 < s < 2 ** 20 for s in shape) \
            or math.prod(shape) > 2 ** 26:
        raise DpkitError(f"{where}: feature '{name}' has no valid shape ({shape!r})")
    return feature["dtype"], tuple(shape)


# ---------------------------------------------------------------- reading
class LeRobotFolder:
    """A local LeRobotDataset folder: its features, tasks and episodes, and each episode's arrays."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        path = self.root / "meta" / "info.json"
        if not path.is_file():
            raise DpkitError(f"{self.root}: not a LeRobot dataset folder (no meta/info.json)")
        info = read_json(path)
        if not isinstance(info, dict) or not isinstance(info.get("features"), dict):
            raise DpkitError(f"{path}: no 'features' mapping")
        self.version = str(info.get("codebase_version", ""))
        if self.version.startswith("v2"):
            raise DpkitError(f"{path}: a LeRobot {self.version} dataset; convert it to v3.0 first "
                             f"(python -m lerobot.scripts.convert_dataset_v21_to_v30)")
        if not self.version.startswith("v3"):
            raise DpkitError(f"{path}: codebase_version {self.version!r} is not v3.x")
        fps = info.get("fps")
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps < 10_000:
            raise DpkitError(f"{path}: fps {fps!r} is not a positive number")
        self.info, self.fps = info, float(fps)
        self.features = {name: _check_feature(name, f, str(path)) for name, f in info["features"].items()}
        for key in ("data_path",) + (("video_path",) if self.videos else ()):
            if not isinstance(info.get(key), str) or ".." in info[key] or info[key].startswith("/"):
                raise DpkitError(f"{path}: '{key}' is not a relative path template")
        self.tasks = self._read_tasks()
        self.episodes = self._read_episodes()
        self._table: tuple = (None, None)      # (path, table): episodes come in file order

    @property
    def videos(self) -> list[str]:
        return [k for k, (dtype, _) in self.features.items() if dtype == "video"]

    @property
    def images(self) -> list[str]:
        return [k for k, (dtype, _) in self.features.items() if dtype == "image"]

    def _read_tasks(self) -> list[str]:
        meta = self.root / "meta"
        rows = _parquet(meta / "tasks.parquet").to_pylist() if (meta / "tasks.parquet").exists() else []
        pairs = [(r.get("task_index"), r.get("task", r.get("__index_level_0__"))) for r in rows]
        tasks: dict[int, str] = {}
        for index, text in pairs:
            if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < 2 ** 20:
                raise DpkitError(f"{meta}: a task index is not a small non-negative integer ({index!r})")
            tasks[index] = str(text)
        return [tasks.get(i, "") for i in range(max(tasks) + 1)] if tasks else []

    def _read_episodes(self) -> list[dict]:
        meta = self.root / "meta"
        files = sorted((meta / "episodes").glob("*/*.parquet"))
        if not files:
            raise DpkitError(f"{meta / 'episodes'}: no episode metadata (chunk-*/file-*.parquet)")
        rows = []
        for f in files:
            table = _parquet(f)
            rows += table.select([c for c in table.column_names if not c.startswith("stats/")]).to_pylist()
        for r in rows:
            for key in ("episode_index", "length"):
                v = r.get(key)
                bad = not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < 2 ** 40
                if bad or (key == "length" and v == 0):
                    raise DpkitError(f"{meta}: an episode's {key} is {v!r}")
        rows.sort(key=lambda r: r["episode_index"])
        if len({r["episode_index"] for r in rows}) != len(rows):
            raise DpkitError(f"{meta}: an episode index appears twice")
        return rows

    def _path(self, template_key: str, ep: dict, video_key: str = "") -> Path:
        template = self.info[template_key]
        prefix = f"videos/{video_key}/" if video_key else "data/"
        fields = {"chunk_index": ep.get(f"{prefix}chunk_index"), "file_index": ep.get(f"{prefix}file_index")}
        if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in fields.values()):
            raise DpkitError(f"{self.root}: episode {ep['episode_index']} names no valid file for "
                             f"{video_key or 'its data'}")
        try:
            name = template.format(video_key=video_key, **fields)
        except (KeyError, IndexError, ValueError) as exc:
            raise DpkitError(f"{self.root}: meta/info.json {template_key} does not format ({exc})") from None
        return self.root / name

    def frames(self, ep: dict) -> dict[str, np.ndarray]:
        """The episode's parquet columns (videos and strings left out), in frame order."""
        import pyarrow.compute as pc
        path = self._path("data_path", ep)
        if self._table[0] != path:
            self._table = (path, _parquet(path))
        table = self._table[1]
        if "episode_index" not in table.column_names:
            raise DpkitError(f"{path}: no episode_index column")
        rows = table.filter(pc.equal(table["episode_index"], ep["episode_index"]))
        if "frame_index" in rows.column_names:
            rows = rows.sort_by("frame_index")
        if rows.num_rows != ep["length"]:
            raise DpkitError(f"{path}: episode {ep['episode_index']} has {rows.num_rows} rows, "
                             f"its metadata says {ep['length']}")
        out = {}
        for name in rows.column_names:
            dtype, shape = self.features.get(name, ("", ()))
            if dtype in ("video", "string", "") or name.startswith("__"):
                continue
            out[name] = _column(rows[name], dtype, shape, rows.num_rows, f"{path}: column '{name}'", self.root)
        return out

    def video(self, ep: dict, key: str) -> np.ndarray:
        """The episode's frames of camera ``key``, uint8 T x H x W x 3."""
        path = self._path("video_path", ep, key)
        start = ep.get(f"videos/{key}/from_timestamp")
        if isinstance(start, bool) or not isinstance(start, (int, float)) or not 0 <= start < 1e9:
            raise DpkitError(f"{self.root}: episode {ep['episode_index']} has no valid {key} from_timestamp")
        frames = decode_video(path, start, ep["length"], self.fps)
        _, shape = self.features[key]
        if frames.shape[1:] != tuple(shape):
            raise DpkitError(f"{path}: frames are {frames.shape[1:]}, meta/info.json says {tuple(shape)}")
        return frames


def _column(col, dtype: str, shape: tuple, n: int, where: str, root: Path) -> np.ndarray:
    pa, _ = _arrow()
    if dtype == "image":
        return np.stack([_png(v, where, root) for v in col.to_pylist()])
    if dtype not in NUMERIC:
        raise DpkitError(f"{where}: dtype {dtype!r} is not numeric")
    values = col.combine_chunks() if hasattr(col, "combine_chunks") else col
    while pa.types.is_list(values.type) or pa.types.is_fixed_size_list(values.type) \
            or pa.types.is_large_list(values.type):
        if values.null_count:
            raise DpkitError(f"{where}: has missing values")
        values = values.flatten()
    if values.null_count:
        raise DpkitError(f"{where}: has missing values")
    arr = np.asarray(values.to_numpy(zero_copy_only=False))
    if arr.dtype == object or arr.size != n * math.prod(shape):
        raise DpkitError(f"{where}: holds {arr.size} values, not {n} x {list(shape)}")
    return arr.astype(dtype, copy=False).reshape((n,) if shape == (1,) else (n,) + shape)


def _png(value, where: str, root: Path) -> np.ndarray:
    from PIL import Image
    if not isinstance(value, dict):
        raise DpkitError(f"{where}: an image is not a {{bytes, path}} record")
    data = value.get("bytes")
    if data is None and isinstance(value.get("path"), str):
        p = (root / value["path"]).resolve()
        if root.resolve() not in p.parents or not p.is_file():
            raise DpkitError(f"{where}: an image names a file outside the dataset or none")
        data = p.read_bytes()
    try:
        img = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    except Exception:  # noqa: BLE001 - PIL raises many kinds for damaged bytes
        raise DpkitError(f"{where}: an image does not decode") from None
    return img


def decode_video(path: Path, start: float, n: int, fps: float) -> np.ndarray:
    """``n`` frames from ``start`` seconds on (within half a frame), as uint8 RGB."""
    import av
    if not path.is_file():
        raise DpkitError(f"{path}: missing (the dataset's metadata names it)")
    frames = []
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            if start > 0:
                container.seek(int(start / stream.time_base), stream=stream, backward=True)
            for f in container.decode(stream):
                if f.pts is not None and float(f.pts * stream.time_base) < start - 0.5 / fps:
                    continue
                frames.append(f.to_ndarray(format="rgb24"))
                if len(frames) == n:
                    break
    except (av.error.FFmpegError, IndexError) as exc:
        raise DpkitError(f"{path}: the video does not decode ({type(exc).__name__})") from None
    if len(frames) != n:
        raise DpkitError(f"{path}: {len(frames)} frames from {start:.3f} s on, the episode has {n}")
    return np.stack(frames)
