"""Writing LeRobotDataset v3.0 folders (the layout is described in ``dpkit.data.lerobot_v3``)."""

from __future__ import annotations

import io
import json
import os
from fractions import Fraction
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.lerobot_v3 import (BOOKKEEPING, CHUNKS_SIZE, CODEBASE_VERSION, DATA_FILE_MB, DATA_PATH,
                                   EPISODES_PATH, NUMERIC, QUANTILES, VIDEO_CODEC, VIDEO_FILE_MB, VIDEO_PATH,
                                   _arrow)

def _stats(arr: np.ndarray, image: bool) -> dict:
    """LeRobot's per-feature statistics (images: per channel, scaled to [0, 1], shape C x 1 x 1)."""
    a = arr.astype(np.float64)
    if image:
        a = np.moveaxis(a, -1, 1).reshape(len(arr), arr.shape[-1], -1) / 255.0   # T x C x pixels
        flat = np.moveaxis(a, 1, 0).reshape(arr.shape[-1], -1)                   # C x everything
        shaped = lambda v: v.reshape(-1, 1, 1).tolist()  # noqa: E731
        stats = {"min": shaped(flat.min(1)), "max": shaped(flat.max(1)), "mean": shaped(flat.mean(1)),
                 "std": shaped(flat.std(1)), "count": [len(arr)]}
        for q in QUANTILES:
            stats[f"q{q:02d}"] = shaped(np.percentile(flat, q, axis=1))
        return stats
    flat = a.reshape(len(arr), -1)
    stats = {"min": flat.min(0).tolist(), "max": flat.max(0).tolist(), "mean": flat.mean(0).tolist(),
             "std": flat.std(0).tolist(), "count": [len(arr)]}
    for q in QUANTILES:
        stats[f"q{q:02d}"] = np.percentile(flat, q, axis=0).tolist()
    return stats


def _feature_info(dtype: str, shape: tuple, fps: float) -> dict:
    out = {"dtype": dtype, "shape": list(shape),
           "names": ["height", "width", "channels"] if dtype in ("video", "image") else None}
    if dtype == "video":
        out["info"] = {"video.height": shape[0], "video.width": shape[1], "video.codec": VIDEO_CODEC["info"],
                       "video.pix_fmt": "yuv420p", "video.fps": fps, "video.channels": shape[2],
                       "has_audio": False, "video.g": VIDEO_CODEC["g"], "video.crf": VIDEO_CODEC["crf"],
                       "is_depth_map": False}
    return out


class _VideoFile:
    """One camera's current mp4: episodes appended one after another at ``fps``."""

    def __init__(self, path: Path, shape: tuple, fps: float):
        import av
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.frames = path, 0
        self.container = av.open(str(path), mode="w", format="mp4")
        self.stream = self.container.add_stream(VIDEO_CODEC["name"], rate=Fraction(fps).limit_denominator(1001))
        self.stream.width, self.stream.height, self.stream.pix_fmt = shape[1], shape[0], "yuv420p"
        self.stream.options = {"crf": str(VIDEO_CODEC["crf"]), "g": str(VIDEO_CODEC["g"]),
                               "preset": "veryfast", "threads": "1"}

    def add(self, frames: np.ndarray) -> None:
        import av
        for f in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(f[..., :3]), format="rgb24")
            frame.pts = self.frames
            self.container.mux(self.stream.encode(frame))
            self.frames += 1

    def close(self) -> None:
        self.container.mux(self.stream.encode(None))
        self.container.close()


class V3Writer:
    """Writes a LeRobotDataset v3.0 folder one episode at a time; ``close()`` writes the metadata.

    ``features``: name -> (dtype, shape), dtype one of NUMERIC, ``image`` (PNG in parquet) or
    ``video`` (an mp4 per camera). Arrays come per episode, T x shape (images T x H x W x 3 uint8).
    """

    def __init__(self, root: Path, fps: float, features: dict[str, tuple[str, tuple]], robot_type=None):
        self.root, self.fps, self.robot_type = Path(root), float(fps), robot_type
        self.features = dict(features)
        for name, (dtype, shape) in self.features.items():
            if dtype in ("image", "video"):
                if len(shape) != 3 or shape[-1] != 3:
                    raise DpkitError(f"feature '{name}': LeRobot images are H x W x 3, not {list(shape)}")
                if dtype == "video" and (shape[0] % 2 or shape[1] % 2):
                    raise DpkitError(f"feature '{name}': a video needs even height and width, not {list(shape)}")
            elif dtype not in NUMERIC or len(shape) != 1:
                raise DpkitError(f"feature '{name}': LeRobot export takes per-step vectors or images, "
                                 f"not {dtype} {list(shape)} (leave it out with --exclude {name})")
        self.tasks: list[str] = []
        self.episodes: list[dict] = []
        self.frames = 0
        self._rows: list = []            # pending tables of the current data file
        self._rows_bytes = 0
        self._data_file = 0
        self._videos: dict[str, _VideoFile] = {}
        self._video_file = {k: 0 for k, (d, _) in self.features.items() if d == "video"}
        self._all: dict[str, list] = {k: [] for k in list(self.features) + list(BOOKKEEPING)}

    def _spec(self, name: str) -> tuple[str, tuple]:
        """(dtype, per-step shape) of a feature or of a bookkeeping column."""
        return self.features.get(name) or (BOOKKEEPING[name], (1,))

    @staticmethod
    def _chunk_file(counter: int) -> tuple[int, int]:
        return counter // CHUNKS_SIZE, counter % CHUNKS_SIZE

    def add_episode(self, arrays: dict[str, np.ndarray], task: str) -> None:
        pa, _ = _arrow()
        e = len(self.episodes)
        n = len(next(iter(arrays.values())))
        if set(arrays) != set(self.features) or any(len(a) != n for a in arrays.values()):
            raise DpkitError(f"episode {e}: features {sorted(arrays)} are of unequal lengths "
                             f"or not {sorted(self.features)}")
        if task not in self.tasks:
            self.tasks.append(task)
        task_index = self.tasks.index(task)
        book = {"timestamp": (np.arange(n) / self.fps).astype(np.float32), "frame_index": np.arange(n),
                "episode_index": np.full(n, e), "index": self.frames + np.arange(n),
                "task_index": np.full(n, task_index)}
        columns = {}
        row = {"episode_index": e, "tasks": [task], "length": n}
        chunk, file = self._chunk_file(self._data_file)
        row.update({"data/chunk_index": chunk, "data/file_index": file,
                    "dataset_from_index": self.frames, "dataset_to_index": self.frames + n})
        for name, (dtype, shape) in self.features.items():
            arr = np.asarray(arrays[name])
            if dtype == "video":
                row.update(self._add_video(name, arr))
                continue
            if dtype == "image":
                columns[name] = pa.array([{"bytes": _png_bytes(f), "path": f"frame-{t:06d}.png"}
                                          for t, f in enumerate(arr)],
                                         type=pa.struct([("bytes", pa.binary()), ("path", pa.string())]))
            elif shape == (1,):
                columns[name] = pa.array(arr.reshape(n).astype(dtype))
            else:
                flat = pa.array(arr.reshape(n, shape[0]).astype(dtype).reshape(-1))
                columns[name] = pa.FixedSizeListArray.from_arrays(flat, shape[0])
        for name, dtype in BOOKKEEPING.items():
            columns[name] = pa.array(book[name].astype(dtype))
        for name in list(self.features) + list(BOOKKEEPING):
            dtype, shape = self._spec(name)
            values = arrays[name] if name in arrays else book[name]
            for stat, v in _stats(np.asarray(values).reshape((n,) + tuple(shape)), dtype in ("image", "video")).items():
                row[f"stats/{name}/{stat}"] = v
            if dtype not in ("image", "video"):
                self._all[name].append(np.asarray(values).reshape(n, -1))
            else:                                       # images: statistics from about 8 frames per episode
                self._all[name].append(np.asarray(values)[:: max(1, n // 8)])
        table = pa.table(columns)       # features in order (videos are files), then bookkeeping
        self._rows.append(table)
        self._rows_bytes += table.nbytes
        self.episodes.append(row)
        self.frames += n
        if self._rows_bytes > DATA_FILE_MB * 2 ** 20:
            self._flush_data()
            self._data_file += 1

    def _add_video(self, name: str, frames: np.ndarray) -> dict:
        video = self._videos.get(name)
        if video is not None and video.path.stat().st_size > VIDEO_FILE_MB * 2 ** 20:
            video.close()
            self._video_file[name] += 1
            video = None
        if video is None:
            chunk, file = self._chunk_file(self._video_file[name])
            path = self.root / VIDEO_PATH.format(video_key=name, chunk_index=chunk, file_index=file)
            video = self._videos[name] = _VideoFile(path, self.features[name][1], self.fps)
        start = video.frames / self.fps
        video.add(frames)
        chunk, file = self._chunk_file(self._video_file[name])
        return {f"videos/{name}/chunk_index": chunk, f"videos/{name}/file_index": file,
                f"videos/{name}/from_timestamp": start, f"videos/{name}/to_timestamp": video.frames / self.fps}

    def _flush_data(self) -> None:
        pa, pq = _arrow()
        if not self._rows:
            return
        chunk, file = self._chunk_file(self._data_file)
        path = self.root / DATA_PATH.format(chunk_index=chunk, file_index=file)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = pa.concat_tables(self._rows)
        pq.write_table(table.replace_schema_metadata({"huggingface": json.dumps(self._hf_features(table))}), path)
        self._rows, self._rows_bytes = [], 0

    def _hf_features(self, table) -> dict:
        """The ``huggingface`` schema note that lets ``datasets`` read the columns as LeRobot does."""
        out = {}
        for name in table.column_names:
            dtype, shape = self._spec(name)
            if dtype == "image":
                out[name] = {"_type": "Image"}
            elif shape == (1,):
                out[name] = {"dtype": dtype, "_type": "Value"}
            else:
                out[name] = {"feature": {"dtype": dtype, "_type": "Value"}, "length": shape[0], "_type": "List"}
        return {"info": {"features": out}}

    def close(self) -> None:
        pa, pq = _arrow()
        if not self.episodes:
            raise DpkitError("nothing to export: the store has no episodes")
        self._flush_data()
        for video in self._videos.values():
            video.close()
        meta = self.root / "meta"
        for row in self.episodes:
            row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = 0, 0
        path = self.root / EPISODES_PATH.format(chunk_index=0, file_index=0)
        path.parent.mkdir(parents=True, exist_ok=True)
        pq.write_table(pa.Table.from_pylist(self.episodes), path)
        tasks = pa.table({"task_index": pa.array(range(len(self.tasks)), pa.int64()),
                          "task": pa.array(self.tasks, pa.string())})
        pandas_note = {"index_columns": ["task"], "column_indexes": [],
                       "columns": [{"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                                    "numpy_type": "int64", "metadata": None},
                                   {"name": "task", "field_name": "task", "pandas_type": "unicode",
                                    "numpy_type": "object", "metadata": None}],
                       "attributes": {}, "creator": {"library": "pyarrow", "version": pa.__version__}}
        pq.write_table(tasks.replace_schema_metadata({"pandas": json.dumps(pandas_note)}), meta / "tasks.parquet")
        stats = {}
        for name, parts in self._all.items():
            dtype, _ = self._spec(name)
            stats[name] = _stats(np.concatenate(parts), dtype in ("image", "video"))
            stats[name]["count"] = [self.frames]
        (meta / "stats.json").write_text(json.dumps(stats, indent=1))
        features = {name: _feature_info(d, s, self.fps) for name, (d, s) in self.features.items()}
        features.update({name: _feature_info(d, (1,), self.fps) for name, d in BOOKKEEPING.items()})
        info = {"codebase_version": CODEBASE_VERSION, "fps": int(self.fps) if self.fps == int(self.fps) else self.fps,
                "features": features, "total_episodes": len(self.episodes), "total_frames": self.frames,
                "total_tasks": len(self.tasks), "chunks_size": CHUNKS_SIZE,
                "data_files_size_in_mb": DATA_FILE_MB, "video_files_size_in_mb": VIDEO_FILE_MB,
                "data_path": DATA_PATH, "video_path": VIDEO_PATH if self._video_file else None,
                "robot_type": self.robot_type, "splits": {"train": f"0:{len(self.episodes)}"}}
        tmp = meta / ".info.json.part"
        tmp.write_text(json.dumps(info, indent=4))
        os.replace(tmp, meta / "info.json")        # info.json last: its presence marks a finished folder


def _png_bytes(frame: np.ndarray) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(frame[..., :3])).save(buf, format="PNG")
    return buf.getvalue()
