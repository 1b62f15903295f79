"""experiments/lib.sh, shared by the shell recipes: a run stopped half-way is resumed, not
taken for a finished training (a training saves its policy at every checkpoint)."""

import json
import subprocess
import sys
from pathlib import Path

LIB = Path(__file__).resolve().parents[1] / "experiments" / "lib.sh"


def _sh(script: str, tmp_path: Path) -> subprocess.CompletedProcess:
    """Run bash with lib.sh sourced, R=tmp_path, and a fake `dpkit` that logs its arguments."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    fake = bin_dir / "dpkit"
    fake.write_text(f'#!/bin/sh\necho "$*" >> "{tmp_path}/calls.txt"\n')
    fake.chmod(0o755)
    py_dir = Path(sys.executable).parent
    env = {"PATH": f"{bin_dir}:{py_dir}:/usr/bin:/bin", "R": str(tmp_path)}
    return subprocess.run(["bash", "-c", f'set -euo pipefail; . "{LIB}"; {script}'], env=env,
                          capture_output=True, text=True, timeout=60, check=False)


def _policy(run: Path, step: int, total: int) -> None:
    (run / "policy").mkdir(parents=True)
    (run / "policy" / "policy.json").write_text(json.dumps({"step": step, "train_steps_total": total}))


def _calls(tmp_path: Path) -> list[str]:
    f = tmp_path / "calls.txt"
    return f.read_text().splitlines() if f.exists() else []


def test_trained_is_true_only_at_the_last_step(tmp_path):
    _policy(tmp_path / "done", 15000, 15000)
    _policy(tmp_path / "half", 3000, 15000)
    (tmp_path / "bad" / "policy").mkdir(parents=True)
    (tmp_path / "bad" / "policy" / "policy.json").write_text("{not json")
    for name, want in (("done", 0), ("half", 1), ("bad", 1), ("missing", 1)):
        assert _sh(f'trained "{tmp_path / name}"', tmp_path).returncode == want, name


def test_train_run_skips_resumes_or_starts(tmp_path):
    _policy(tmp_path / "done", 10, 10)
    _policy(tmp_path / "half", 4, 10)
    (tmp_path / "half" / "train_state").mkdir()
    (tmp_path / "half" / "train_state" / "state.json").write_text("{}")
    r = _sh(f'train_run "{tmp_path / "done"}" --seed 0; train_run "{tmp_path / "half"}" --seed 1; '
            f'train_run "{tmp_path / "new"}" --seed 2 --train.steps 10', tmp_path)
    assert r.returncode == 0, r.stderr
    assert _calls(tmp_path) == [f"train --resume {tmp_path / 'half'} --progress false",
                                f"train --seed 2 --train.steps 10 --out {tmp_path / 'new'}"]
    if Path("/usr/bin/time").exists():
        times = (tmp_path / "times.txt").read_text()
        assert "dpkit train --resume" in times and "dpkit train --seed 2" in times


def test_every_shell_recipe_trains_through_train_run():
    users = []
    for script in sorted(LIB.parent.glob("*.sh")):
        text = script.read_text()
        if script == LIB:
            continue
        assert "policy/policy.json" not in text, f"{script.name}: skips on policy.json (saved mid-training)"
        assert "dpkit train" not in text, f"{script.name}: trains without train_run"
        if "train_run" in text:
            assert "lib.sh" in text, f"{script.name}: uses train_run without sourcing lib.sh"
            users.append(script.name)
    assert {"state-goal.sh", "defaults-ablation.sh", "defaults-screen.sh"} <= set(users)
