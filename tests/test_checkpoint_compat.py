"""Checkpoints of the version-1 layout (sampler and steps beside the config, consistency
students as their own kind) load and act exactly as they did when they were written."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from dpkit.factory import load_policy
from dpkit.policy.checkpoint import read_meta

DATA = Path(__file__).parent / "data" / "policy-v1"
EXPECTED = json.loads((DATA / "expected.json").read_text())


@pytest.mark.parametrize("name", sorted(EXPECTED["policies"]))
def test_version1_checkpoint_gives_the_actions_it_gave_when_written(name):
    want = EXPECTED["policies"][name]
    raw = json.loads((DATA / name / "policy.json").read_text())
    assert raw["schema_version"] == 1 and "default_steps" in raw     # the file really is the old layout
    meta = read_meta(DATA / name)
    assert meta["schema_version"] == 2 and meta["kind"] == "diffusion"
    assert "sampler" not in meta and "default_steps" not in meta
    policy = load_policy(DATA / name)
    assert (policy.sampler, policy.default_steps) == (want["sampler"], want["default_steps"])
    obs = {k: np.asarray(v, np.float32) for k, v in EXPECTED["obs"].items()}
    for call in want["calls"]:
        gens = [torch.Generator().manual_seed(s) for s in EXPECTED["noise_seeds"]]
        got = policy.predict_chunk(obs, steps=call["steps"], generators=gens, sampler=call["sampler"])
        # float32 kernels round differently on other CPUs (AVX2 / AVX-512): dpmsolver's 3 steps
        # of this untrained net reach ~2000 and moved by 1.2e-3 on another machine; other
        # noise, a layout, sampler or step change moves the actions by ~0.1-1 (scale ~0.8)
        np.testing.assert_allclose(got, np.asarray(call["actions"]), rtol=2e-4, atol=1e-5,
                                   err_msg=f"{name} {call['sampler']} {call['steps']}")


def test_resaved_version1_checkpoint_keeps_its_sampling(tmp_path):
    policy = load_policy(DATA / "consistency")
    policy.save(tmp_path / "again")
    meta = json.loads((tmp_path / "again" / "policy.json").read_text())
    assert meta["schema_version"] == 2 and "sampler" not in meta
    assert meta["policy_config"]["diffusion"]["sampler"] == "consistency"
    again = load_policy(tmp_path / "again")
    assert (again.sampler, again.default_steps) == ("consistency", 1)
