"""dpkit export-policy: one ONNX graph per chunk, the same actions as eager on the same
noise, and the same episodes through dpkit eval."""

import json

import numpy as np
import pytest
import torch

pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")

from dpkit.config import DpkitError, from_dict  # noqa: E402
from dpkit.engines.onnx import PARITY_TOL, example_obs, export_onnx, load_onnx_policy  # noqa: E402
from dpkit.factory import load_policy  # noqa: E402
from dpkit.policy.config import PolicyConfig  # noqa: E402
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_diffusion_policy  # noqa: E402
from dpkit.policy.normalizer import Normalizer  # noqa: E402

from conftest import run_cli  # noqa: E402


def _image_policy(tmp_path, prediction="sample"):
    """An untrained RGB + state policy at a small size (32x32 images, 28x28 crop, no stem pool:
    a 2x2 map at the spatial softmax, where a 1x1 map would make every image look the same)."""
    cfg = from_dict(PolicyConfig, {"obs": ["state", "rgb"], "encoder": {"widths": [8, 8, 16, 16], "crop": 28,
                                   "keypoints": 4, "feature_dim": 8, "group_size": 8, "stem_pool": False},
                                   "unet": {"down_dims": [16, 32], "step_embed_dim": 16},
                                   "diffusion": {"prediction_type": prediction}})
    stats = {"ee_pos": {"min": [-0.5, -0.5, 0.0], "max": [0.5, 0.5, 0.3]},
             "cube_pose": {"min": [-0.4, -0.4, -1.0, -1.0], "max": [0.4, 0.4, 1.0, 1.0]},
             "action": {"min": [-0.02, -0.02], "max": [0.02, 0.02]}}
    policy = DiffusionPolicy.build(cfg, lowdim_dim=7, action_dim=2, normalizer=Normalizer(stats),
                                   meta={"env_config": {"image_size": 32}})
    torch.manual_seed(0)
    with torch.no_grad():                      # untrained weights, but not the initial zeros of the last layers
        for p in policy.model.parameters():
            p.add_(0.05 * torch.randn_like(p))
    return policy.save(tmp_path / "rgb-policy")


def _gens(n, base=0):
    return [torch.Generator().manual_seed(base + i) for i in range(n)]


@pytest.mark.parametrize("sampler,steps,draws", [("ddim", 2, 1), ("ddim_grid", 3, 1), ("consistency", 2, 2),
                                                ("ddpm", 10, 10), ("ddpm_trailing", 3, 4)])
def test_the_exported_chunk_equals_eager_on_the_same_noise_at_any_batch(tmp_path, tiny_policy, sampler, steps, draws):
    facts = export_onnx(tiny_policy, steps, tmp_path / "x", sampler=sampler)
    assert facts["parity"]["max_abs_diff"] <= PARITY_TOL and facts["noise_draws"] == draws
    eager = load_diffusion_policy(tiny_policy, sampler=sampler)
    onnx = load_policy(tmp_path / "x")             # through the one loader, as dpkit eval loads it
    assert type(onnx).__name__ == "OnnxPolicy" and onnx.default_steps == steps and not onnx.supports_guidance
    obs = example_obs(eager, 5, seed=7)             # another batch size than the export's
    a = eager.predict_chunk(obs, steps=steps, generators=_gens(5, 100))
    b = onnx.predict_chunk(obs, generators=_gens(5, 100))
    assert a.shape == b.shape == (5, eager.horizon, eager.action_dim)
    assert np.abs(a - b).max() <= PARITY_TOL
    c = onnx.predict_chunk(obs, generators=_gens(5, 200))          # other noise: another chunk
    assert np.abs(c - b).max() > 10 * PARITY_TOL


def test_an_image_policy_exports_with_its_encoder(tmp_path):
    ckpt = _image_policy(tmp_path)
    facts = export_onnx(ckpt, 2, tmp_path / "x")
    assert facts["inputs"] == ["lowdim", "image.rgb", "noise"] and facts["parity"]["max_abs_diff"] <= PARITY_TOL
    eager, onnx = load_diffusion_policy(ckpt), load_onnx_policy(tmp_path / "x")
    obs = example_obs(eager, 3, seed=1)
    assert obs["rgb"].shape == (3, 2, 32, 32, 3)
    a = eager.predict_chunk(obs, steps=2, generators=_gens(3))
    assert np.abs(a - onnx.predict_chunk(obs, generators=_gens(3))).max() <= PARITY_TOL
    obs["rgb"] = 255 - obs["rgb"]                   # the images reach the graph: other images, other chunk
    assert np.abs(a - onnx.predict_chunk(obs, generators=_gens(3))).max() > 10 * PARITY_TOL


def test_export_writes_the_checkpoint_s_own_facts_and_refuses_what_it_cannot_do(tmp_path, tiny_policy):
    export_onnx(tiny_policy, 1, tmp_path / "x")
    meta = json.loads((tmp_path / "x" / "policy.json").read_text())
    src = json.loads((tiny_policy / "policy" / "policy.json").read_text())
    assert meta["kind"] == "onnx" and meta["export"]["steps"] == 1 and meta["env_config"] == src["env_config"]
    assert sorted(p.name for p in (tmp_path / "x").iterdir()) == ["policy.json", "policy.onnx"]
    onnx = load_policy(tmp_path / "x")
    obs = example_obs(onnx, 1)
    with pytest.raises(DpkitError, match="samples at K = 1 only"):
        onnx.predict_chunk(obs, steps=4)
    with pytest.raises(DpkitError, match="sampler is fixed at export"):
        load_policy(tmp_path / "x", sampler="ddim")
    with pytest.raises(DpkitError, match="supports the samplers"):
        export_onnx(tiny_policy, 2, tmp_path / "y", sampler="dpmsolver")
    assert not (tmp_path / "y").exists()
    assert onnx.to("cpu") is onnx
    with pytest.raises(DpkitError, match="CPU or a CUDA GPU"):
        onnx.to("mps")
    import onnxruntime as ort
    if "CUDAExecutionProvider" not in ort.get_available_providers():
        with pytest.raises(DpkitError, match="no CUDA provider"):
            onnx.to("cuda")
    with pytest.raises(DpkitError, match="fp32 only"):
        onnx.set_precision("bf16")


def test_dpkit_eval_of_the_export_gives_the_eager_episodes(tmp_path, tiny_policy, capsys):
    code, out, err = run_cli(["export-policy", str(tiny_policy), "--steps", "2", "--out", str(tmp_path / "x")], capsys)
    assert code == 0, err
    assert "max |action - eager|" in out and "dpkit eval" in out
    common = ["--episodes", "3", "--seed", "5", "--workers", "0", "--progress", "false", "--plots", "false",
              "--names", "p"]
    code, _, err = run_cli(["eval", str(tiny_policy), "--steps", "2", "--out", str(tmp_path / "eager"), *common],
                           capsys)
    assert code == 0, err
    code, _, err = run_cli(["eval", str(tmp_path / "x"), "--out", str(tmp_path / "onnx"), *common], capsys)
    assert code == 0, err

    def episodes(d):
        return [json.loads(line) for line in (tmp_path / d / "p" / "episodes.jsonl").read_text().splitlines()]
    for a, b in zip(episodes("eager"), episodes("onnx"), strict=True):
        assert (a["success"], a["steps"], a["nfe"]) == (b["success"], b["steps"], b["nfe"])
        assert np.allclose(a["ee_path"], b["ee_path"], atol=1e-5) and np.allclose(a["cube_path"], b["cube_path"],
                                                                                   atol=1e-5)
