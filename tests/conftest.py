import os

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OMP_NUM_THREADS", "2")

import pytest  # noqa: E402


@pytest.fixture(scope="session")
def env():
    from dpkit.envs.push_cube import PushCubeEnv
    e = PushCubeEnv()
    yield e
    e.close()


def run_cli(argv, capsys):
    """Run ``dpkit argv``; return (exit code, stdout, stderr)."""
    from dpkit.cli.main import main
    with pytest.raises(SystemExit) as info:
        main(list(argv))
    out = capsys.readouterr()
    return info.value.code, out.out, out.err
