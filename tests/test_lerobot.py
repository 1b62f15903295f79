"""LeRobotDataset v3.0 interop, checked against a folder LeRobot 0.6.1 itself wrote.

``tests/data/lerobot_v3_tiny`` and its ``.expected.npz`` come from
``benchmarks/lerobot_interop/make_fixture.py`` run in LeRobot's own venv: the arrays that went
in and the video frames LeRobotDataset decodes back. ``benchmarks/lerobot_interop/run.sh``
checks the other direction (LeRobot loading what dpkit wrote), which needs that venv.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import run_cli
from dpkit.config import DpkitError
from dpkit.data.lerobot import import_lerobot
from dpkit.data.store import EpisodeStore

FIXTURE = Path(__file__).parent / "data" / "lerobot_v3_tiny"
EXPECTED = Path(__file__).parent / "data" / "lerobot_v3_tiny.expected.npz"


def _tree_digest(root: Path) -> dict:
    import hashlib
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _toy_store(path, episodes=3, size=16):
    rng = np.random.default_rng(0)
    store = EpisodeStore.create(path, {"observation_keys": {"lowdim": ["pos"], "image": ["cam"]},
                                       "action_key": "action", "fps": 10.0, "tasks": ["reach", "push"]})
    yy, xx = np.mgrid[0:size, 0:size]
    for e in range(episodes):
        T = 4 + e
        cam = np.stack([np.stack([(8 * xx + 10 * t) % 256, 8 * yy, np.full_like(xx, 40 * e)], -1)
                        for t in range(T)]).astype(np.uint8)
        store.append_episode({"pos": rng.normal(size=(T, 2)).astype(np.float32),
                              "action": rng.normal(size=(T, 2)).astype(np.float32),
                              "reward": rng.normal(size=T).astype(np.float32), "cam": cam},
                             {"seed": 100 + e, "return": float(e) / 3, "task_index": e % 2})
    return store


# ---------------------------------------------------------------- reading what LeRobot wrote
def test_import_of_the_lerobot_written_fixture(tmp_path, capsys):
    before = _tree_digest(FIXTURE)
    code, out, err = run_cli(["import", str(FIXTURE), "--out", str(tmp_path / "a.zarr")], capsys)
    assert code == 0, err
    assert _tree_digest(FIXTURE) == before                    # the source is only read
    store = EpisodeStore.open(tmp_path / "a.zarr")
    assert store.lengths().tolist() == [5, 6, 7] and store.attrs["fps"] == 10.0
    assert store.attrs["observation_keys"] == {
        "lowdim": ["observation.state", "observation.environment_state"],
        "image": ["observation.images.top", "observation.images.wrist"]}
    assert store.attrs["action_key"] == "action"
    assert store.attrs["tasks"] == ["push the cube", "reach"] and store.meta("task_index").tolist() == [0, 1, 0]
    assert store.attrs["source"]["codebase_version"] == "v3.0"
    want = np.load(EXPECTED)
    for e in range(3):
        ep = store.episode(e)
        for key, name in (("observation.state", "state"), ("observation.environment_state", "env"),
                          ("action", "action"), ("observation.images.wrist", "wrist")):
            np.testing.assert_array_equal(ep[key], want[f"{name}_{e}"])        # vectors and PNG: exact
        top = ep["observation.images.top"].astype(int)
        assert top.shape == (5 + e, 32, 32, 3)
        # the AV1 video decodes to LeRobot's own frames (same decoder library; within 2 levels)
        assert np.abs(top - want[f"top_decoded_{e}"]).max() <= 2
        assert np.abs(top - want[f"top_{e}"]).mean() < 6                      # and near what went in


def test_export_has_lerobot_s_own_layout(tmp_path, capsys):
    """Every file, column type, feature field and metadata key that LeRobot wrote, dpkit writes."""
    src = _toy_store(tmp_path / "a.zarr")
    code, _, err = run_cli(["export", str(src.path), "--format", "lerobot", "--out", str(tmp_path / "lr"),
                            "--video"], capsys)
    assert code == 0, err
    ours, theirs = tmp_path / "lr", FIXTURE
    norm = lambda p, root, cam: str(p.relative_to(root)).replace(cam, "CAM")  # noqa: E731
    files = lambda root, cam: {norm(p, root, cam) for p in root.rglob("*")   # noqa: E731
                               if p.is_file() and p.name not in ("dpkit.json", ".dpkit-output.json")}
    assert files(ours, "observation.images.cam") == files(theirs, "observation.images.top")
    info_o, info_t = (json.loads((r / "meta" / "info.json").read_text()) for r in (ours, theirs))
    assert set(info_o) == set(info_t) and info_o["codebase_version"] == info_t["codebase_version"]
    for key in ("data_path", "video_path", "chunks_size"):
        assert info_o[key] == info_t[key]
    by_dtype = lambda info: {f["dtype"] if f["dtype"] in ("video", "image") else "vector": set(f)  # noqa: E731
                             for f in info["features"].values()}
    assert by_dtype(info_o)["vector"] == by_dtype(info_t)["vector"]
    assert by_dtype(info_o)["video"] == by_dtype(info_t)["video"]
    assert set(info_o["features"]["observation.images.cam"]["info"]) <= \
        set(info_t["features"]["observation.images.top"]["info"])
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert info_o["features"][name] == info_t["features"][name]
    # data parquet: vectors as fixed-size lists, scalars as scalars, bookkeeping as LeRobot has it
    data_o = pq.read_table(ours / "data/chunk-000/file-000.parquet")
    data_t = pq.read_table(theirs / "data/chunk-000/file-000.parquet")
    assert data_o.schema.field("observation.pos").type == data_t.schema.field("action").type   # both 2-vectors
    assert data_o.schema.field("reward").type == data_t.schema.field("timestamp").type         # float scalars
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert data_o.schema.field(name).type == data_t.schema.field(name).type
    assert b"huggingface" in data_o.schema.metadata
    # episodes parquet: the same columns (the camera renamed), stats included
    cols = lambda path, cam: {c.replace(cam, "CAM").split("/")[0] + "/" + c.split("/")[-1]  # noqa: E731
                              if c.startswith("stats/") else c.replace(cam, "CAM")
                              for c in pq.read_table(path).column_names}
    ep_o = cols(ours / "meta/episodes/chunk-000/file-000.parquet", "observation.images.cam")
    ep_t = cols(theirs / "meta/episodes/chunk-000/file-000.parquet", "observation.images.top")
    assert ep_o == ep_t
    tasks_o, tasks_t = (pq.read_table(r / "meta/tasks.parquet") for r in (ours, theirs))
    assert tasks_o.schema.names == tasks_t.schema.names
    assert json.loads(tasks_o.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    stats_o, stats_t = (json.loads((r / "meta/stats.json").read_text()) for r in (ours, theirs))
    assert set(stats_o["action"]) == set(stats_t["action"])
    assert np.asarray(stats_o["observation.images.cam"]["mean"]).shape == (3, 1, 1)


@pytest.mark.parametrize("video", [False, True])
def test_export_import_round_trip(tmp_path, capsys, video):
    src = _toy_store(tmp_path / "a.zarr")
    args = ["export", str(src.path), "--format", "lerobot", "--out", str(tmp_path / "lr")]
    code, _, err = run_cli(args + (["--video"] if video else []), capsys)
    assert code == 0, err
    info = json.loads((tmp_path / "lr" / "meta" / "info.json").read_text())
    assert info["features"]["observation.images.cam"]["dtype"] == ("video" if video else "image")
    assert info["total_episodes"] == 3 and info["total_frames"] == 4 + 5 + 6
    code, _, err = run_cli(["import", str(tmp_path / "lr"), "--out", str(tmp_path / "b.zarr")], capsys)
    assert code == 0, err
    back = EpisodeStore.open(tmp_path / "b.zarr")
    assert back.keys == src.keys and back.attrs["tasks"] == ["reach", "push"]
    assert back.attrs["observation_keys"] == src.attrs["observation_keys"]
    for k in ("pos", "action", "reward"):
        np.testing.assert_array_equal(src.load([k])[k], back.load([k])[k])
    cam_a, cam_b = src.load(["cam"])["cam"].astype(int), back.load(["cam"])["cam"].astype(int)
    if video:
        assert cam_a.shape == cam_b.shape and np.abs(cam_a - cam_b).mean() < 3
    else:
        np.testing.assert_array_equal(cam_a, cam_b)
    for name in ("seed", "return", "task_index"):
        np.testing.assert_array_equal(src.meta(name), back.meta(name))


def test_export_task_flag_and_one_line_errors(tmp_path, capsys):
    src = _toy_store(tmp_path / "a.zarr")
    code, _, err = run_cli(["export", str(src.path), "--format", "lerobot", "--out", str(tmp_path / "lr"),
                            "--task", "reach"], capsys)
    assert code == 0, err
    assert pq.read_table(tmp_path / "lr/meta/tasks.parquet").column("task").to_pylist() == ["reach"]
    odd = EpisodeStore.create(tmp_path / "odd.zarr", {"observation_keys": {"lowdim": ["pos"], "image": ["cam"]},
                                                      "action_key": "action"})
    odd.append_episode({"pos": np.zeros((3, 2), np.float32), "action": np.zeros((3, 2), np.float32),
                        "cam": np.zeros((3, 7, 7, 3), np.uint8)})
    code, _, err = run_cli(["export", str(odd.path), "--format", "lerobot", "--out", str(tmp_path / "o"),
                            "--video"], capsys)
    assert code == 2 and "even height and width" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()                     # nothing half-written is left


# ---------------------------------------------------------------- damaged folders
def _copy(tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(FIXTURE, dst)
    return dst


def _edit_info(root: Path, fn) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    fn(info)
    (root / "meta/info.json").write_text(json.dumps(info))


DAMAGE = {
    "v2 folder": (lambda r: _edit_info(r, lambda i: i.update(codebase_version="v2.1")), "convert it to v3.0"),
    "no features": (lambda r: _edit_info(r, lambda i: i.pop("features")), "no 'features'"),
    "bad fps": (lambda r: _edit_info(r, lambda i: i.update(fps=-3)), "fps"),
    "bad shape": (lambda r: _edit_info(r, lambda i: i["features"]["action"].update(shape=[0])), "shape"),
    "escaping template": (lambda r: _edit_info(r, lambda i: i.update(data_path="../x/{chunk_index}.parquet")),
                          "relative path"),
    "truncated data": (lambda r: (r / "data/chunk-000/file-000.parquet").write_bytes(
        (r / "data/chunk-000/file-000.parquet").read_bytes()[:500]), "not a readable parquet"),
    "missing video": (lambda r: shutil.rmtree(r / "videos"), "missing"),
    "broken video": (lambda r: (r / "videos/observation.images.top/chunk-000/file-000.mp4").write_bytes(b"\0" * 64),
                     "video"),
    "no episodes": (lambda r: shutil.rmtree(r / "meta/episodes"), "no episode metadata"),
    "info not json": (lambda r: (r / "meta/info.json").write_text("{oops"), "JSON"),
    "hostile key": (lambda r: _edit_info(r, lambda i: i["features"].update({"../evil": i["features"]["action"]})),
                    "cannot be a store key"),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_a_damaged_folder_is_one_line_and_writes_nothing(tmp_path, capsys, case):
    root = _copy(tmp_path)
    damage, message = DAMAGE[case]
    damage(root)
    before = _tree_digest(root)
    code, _, err = run_cli(["import", str(root), "--out", str(tmp_path / "x.zarr")], capsys)
    assert code == 2 and message in err, err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.zarr").exists() and _tree_digest(root) == before


def test_a_hostile_dpkit_json_key_is_refused(tmp_path):
    root = _copy(tmp_path)
    (root / "meta/dpkit.json").write_text(json.dumps({"keys": {"action": "a/b"}}))
    with pytest.raises(DpkitError, match="cannot be a store key"):
        import_lerobot(root, tmp_path / "x.zarr")
    assert not (tmp_path / "x.zarr").exists()
