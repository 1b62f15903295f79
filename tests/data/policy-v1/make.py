"""Written once by dpkit at commit 91134bb (the version-1 checkpoint layout), run as
``PYTHONPATH=<that checkout>/src python make.py tests/data/policy-v1``: three version-1 checkpoints
(teacher, consistency student, progressive student) of a tiny random-weight state policy and the
actions each gave there on a fixed observation with fixed noise. tests/test_checkpoint_compat.py
loads them with today's dpkit and expects the same actions. Not run by the tests."""
import json, sys
from pathlib import Path
import numpy as np, torch
from dpkit.config import from_dict
from dpkit.policy.config import PolicyConfig
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_policy
from dpkit.distill.consistency import ConsistencyPolicy
from dpkit.policy.normalizer import Normalizer

out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
cfg_d = {"obs": ["state"], "unet": {"down_dims": [16, 32], "step_embed_dim": 16, "kernel_size": 3, "n_groups": 8},
         "diffusion": {"num_train_timesteps": 100}}
norm = Normalizer({"ee_pos": {"min": [0.2, -0.4], "max": [0.8, 0.4]},
                   "cube_pose": {"min": [0.2, -0.4, -1.0, -1.0], "max": [0.8, 0.4, 1.0, 1.0]},
                   "action": {"min": [0.2, -0.4], "max": [0.8, 0.4]}})
obs = {"ee_pos": np.array([[[0.5, 0.0], [0.51, 0.01]], [[0.3, -0.2], [0.31, -0.2]]], np.float32),
       "cube_pose": np.array([[[0.6, 0.1, 0.3], [0.6, 0.1, 0.3]], [[0.4, 0.2, -0.5], [0.4, 0.2, -0.5]]], np.float32)}
specs = {
  "teacher": ({}, {}, DiffusionPolicy, [("ddim", 3), ("ddpm", 3), ("dpmsolver", 3), ("ddim_grid", 2), (None, None)]),
  "consistency": ({"prediction_type": "sample"}, {"kind": "consistency", "sampler": "consistency", "default_steps": 1, "sigma_data": 0.5}, ConsistencyPolicy, [(None, None), (None, 2)]),
  "progressive": ({"prediction_type": "v_prediction", "sampler": "ddim_grid"}, {"sampler": "ddim_grid", "default_steps": 1}, DiffusionPolicy, [(None, None), (None, 2)]),
}
expected = {}
for name, (diff, meta, cls, calls) in specs.items():
    d = json.loads(json.dumps(cfg_d)); d["diffusion"].update(diff)
    cfg = from_dict(PolicyConfig, d)
    torch.manual_seed(7)
    pol = cls.build(cfg, 6, 2, norm, meta={"env_config": {}, "action_mode": "ee_abs", **meta})
    pol.save(out / name)
    loaded = load_policy(out / name)
    rows = []
    for sampler, steps in calls:
        gens = [torch.Generator().manual_seed(100 + i) for i in range(2)]
        a = loaded.predict_chunk(obs, steps=steps, generators=gens, sampler=sampler) if sampler else \
            loaded.predict_chunk(obs, steps=steps, generators=gens)
        rows.append({"sampler": sampler, "steps": steps, "actions": a.tolist()})
    expected[name] = {"class": type(loaded).__name__, "default_steps": loaded.default_steps,
                      "sampler": loaded.sampler, "calls": rows}
(out / "expected.json").write_text(json.dumps({"obs": {k: v.tolist() for k, v in obs.items()},
                                                "noise_seeds": [100, 101], "policies": expected}, indent=1))
print("wrote", out)
