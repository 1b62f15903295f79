import os

os.environ.setdefault("MPLBACKEND", "Agg")
# One torch thread: the suite's networks are tiny, and with more threads than free
# cores (CI neighbours, a parallel job) their many small ops wait on each other —
# a distillation test took 65 s at one thread and over 25 min at two on a loaded machine.
os.environ.setdefault("OMP_NUM_THREADS", "1")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def env():
    from dpkit.envs.push_cube import PushCubeEnv
    e = PushCubeEnv()
    yield e
    e.close()


def load_repo_script(relpath):
    """Import a benchmark or script of the repo (``benchmarks/pool.py``) as a module:
    they are files, not a package, so a test loads them by path."""
    import importlib.util
    from pathlib import Path
    path = Path(__file__).parents[1] / relpath
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_cli(argv, capsys):
    """Run ``dpkit argv``; return (exit code, stdout, stderr)."""
    from dpkit.cli.main import main
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out = capsys.readouterr()
    return info.value.code, out.out, out.err


SMALL_POLICY = ["--policy.unet.down_dims", "16,32", "--policy.unet.step_embed_dim", "16",
                "--policy.encoder.widths", "8,8,16,16", "--policy.encoder.crop", "28",
                "--policy.encoder.keypoints", "4", "--policy.encoder.feature_dim", "8",
                "--policy.encoder.group_size", "8", "--train.warmup_steps", "5", "--progress", "false"]


@pytest.fixture(scope="session")
def tiny_store(tmp_path_factory):
    """3 recorded push-cube episodes, state only (session-wide: copy it before changing it)."""
    from dpkit.record.recorder import RecordConfig, record
    store = tmp_path_factory.mktemp("tiny") / "state.zarr"
    record(RecordConfig(out=str(store), episodes=3, workers=1, progress=False))
    return store


@pytest.fixture(scope="session")
def tiny_policy(tiny_store):
    """A state policy trained for a few steps on 3 recorded episodes (session-wide)."""
    from dpkit.cli.main import main
    store = tiny_store
    out = store.parent / "policy"          # beside its store (tests find it as tiny_policy.parent / "state.zarr")
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(store), "--out", str(out), "--train.steps", "12",
              "--train.ckpt_every", "6", "--train.val_every", "6", *SMALL_POLICY])
    assert e.value.code == 0
    return out
