"""dpkit.serve.adapter: any policy (another framework, another venv) behind dpkit's protocol."""

import json
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest

from conftest import run_cli
from dpkit.config import to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.serve.adapter import description, serve_policy
from dpkit.serve.remote import Client, RemotePolicy

zmq = pytest.importorskip("zmq")


class TowardsTarget:
    """A policy that is not dpkit's: relative EE steps from the EE toward a fixed point."""

    n_obs_steps, horizon, n_action_steps, action_dim, default_steps = 2, 16, 8, 2, 1
    obs_keys, image_keys = ("ee_pos", "cube_pose"), ()

    def __init__(self):
        self.calls, self.shapes, self.last_info = 0, [], {}

    def predict_chunk(self, obs, steps=None, generators=None):
        self.calls += 1
        self.shapes.append({k: v.shape for k, v in obs.items()})
        step = np.clip(np.array([0.6, 0.0]) - obs["ee_pos"][:, -1], -0.01, 0.01)     # (B, 2)
        self.last_info = {"steps": steps or 1, "noise": [type(g).__module__.split(".")[0] for g in generators or []]}
        return np.repeat(step[:, None, :], self.horizon, axis=1).astype(np.float32)


class Serving:
    def __init__(self, policy, meta):
        self.stop, ready = threading.Event(), threading.Event()
        lines = []
        announce = lambda line: (lines.append(line), ready.set())  # noqa: E731
        desc = description(policy, meta, obs_shapes={"ee_pos": [2], "cube_pose": [3]}, name="toy",
                           fingerprint="toy-1", kind="toy-external")
        self.thread = threading.Thread(target=serve_policy, args=(policy, desc), daemon=True,
                                       kwargs={"port": 0, "announce": announce, "stop": self.stop})
        self.thread.start()
        assert ready.wait(10)
        self.address = lines[0].split(" on ")[1].split(" ")[0].replace("tcp://", "")

    def close(self):
        self.stop.set()
        self.thread.join(5)


def _meta():
    env = to_dict(PushCubeConfig(action_mode="ee_rel", max_steps=30))
    return {"env_config": env, "action_mode": "ee_rel", "policy_config": {"obs": ["state"]}}


def test_dpkit_eval_runs_a_foreign_policy(tmp_path, capsys):
    policy = TowardsTarget()
    s = Serving(policy, _meta())
    try:
        with RemotePolicy(s.address) as remote:
            assert remote.description["kind"] == "toy-external" and remote.obs_keys == ("ee_pos", "cube_pose")
        code, out, err = run_cli(["eval", "--remote", s.address, "--episodes", "2", "--workers", "0",
                                  "--out", str(tmp_path / "ev"), "--progress", "false", "--plots", "false"], capsys)
        assert code == 0, err
    finally:
        s.close()
    summary = json.loads((tmp_path / "ev" / "summary.json").read_text())["policies"][0]
    assert summary["episodes"] == 2 and summary["checkpoint_fingerprint"] == "toy-1"
    assert summary["kind"] == "toy-external" and summary["served"]["checkpoint"] == "toy"
    # the foreign policy saw the protocol's arrays: batch, 2 observation steps, per-step sizes
    assert policy.calls >= 2 * (30 // 8)
    assert all(sh["ee_pos"][1:] == (2, 2) and sh["cube_pose"][1:] == (2, 3) for sh in policy.shapes)
    assert set(policy.last_info["noise"]) == {"torch"}


def test_the_adapter_needs_no_torch(tmp_path):
    """In a Python without torch the adapter serves; seeds give numpy generators, states are refused."""
    script = textwrap.dedent(f"""
        import sys, threading
        sys.modules["torch"] = None                 # import torch -> ImportError
        sys.path.insert(0, {str(tmp_path)!r})
        import numpy as np
        from dpkit.serve.adapter import description, serve_policy
        import zmq
        from dpkit.serve.protocol import decode, encode
        from toy import TowardsTarget, META
        p = TowardsTarget()
        stop, ready, lines = threading.Event(), threading.Event(), []
        desc = description(p, META, name="toy")
        t = threading.Thread(target=serve_policy, args=(p, desc), daemon=True,
                             kwargs={{"port": 0, "stop": stop, "announce": lambda l: (lines.append(l), ready.set())}})
        t.start(); ready.wait(10)
        sock = zmq.Context().socket(zmq.REQ)
        sock.connect(lines[0].split(" on ")[1].split(" ")[0])
        def request(header, arrays=None):
            sock.send_multipart(encode({{"protocol": 1, **header}}, arrays))
            return decode(sock.recv_multipart())
        hello = request({{"type": "hello"}})[0]
        obs = {{"obs.ee_pos": np.zeros((2, 2, 2), np.float32), "obs.cube_pose": np.zeros((2, 2, 3), np.float32)}}
        head, arrays = request({{"type": "predict", "seeds": [1, 2]}}, obs)
        refused = request({{"type": "predict"}}, {{**obs, "rng_state": np.zeros((2, 5056), np.uint8)}})[0]["error"]
        print(hello["rng_state_bytes"], head["info"]["noise"], arrays["actions"].shape, "torch" in sys.modules and
              sys.modules["torch"] is not None, "|", refused)
        stop.set(); t.join(5)
    """)
    (tmp_path / "toy.py").write_text(textwrap.dedent(f"""
        import json
        import numpy as np
        META = json.loads({json.dumps(_meta())!r})
    """) + textwrap.dedent(__import__("inspect").getsource(TowardsTarget)))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    assert line.startswith("0 ['numpy', 'numpy'] (2, 16, 2) False |"), line
    assert "no torch: send seeds" in line


def test_bad_requests_to_a_foreign_policy_get_error_replies():
    s = Serving(TowardsTarget(), _meta())
    try:
        c = Client(s.address, timeout_s=10)
        with pytest.raises(Exception, match="observation 'cube_pose' is missing"):
            c.request({"type": "predict"}, {"obs.ee_pos": np.zeros((1, 2, 2), np.float32)})
        with pytest.raises(Exception, match="shape"):
            c.request({"type": "predict"}, {"obs.ee_pos": np.zeros((1, 2, 3), np.float32),
                                            "obs.cube_pose": np.zeros((1, 2, 3), np.float32)})
        head, arrays = c.request({"type": "predict"}, {"obs.ee_pos": np.zeros((1, 2, 2), np.float32),
                                                       "obs.cube_pose": np.zeros((1, 2, 3), np.float32)})
        assert arrays["actions"].shape == (1, 16, 2)                  # still serving
        c.close()
    finally:
        s.close()


class Sleeping(TowardsTarget):
    def predict_chunk(self, obs, steps=None, generators=None):
        time.sleep(0.03)
        return super().predict_chunk(obs, steps, generators)


def test_replies_carry_the_servers_own_time_for_the_policy_call():
    # the adapter's overhead on the same call = round trip - server_ms (benchmarks/peer/latency.py)
    serving = Serving(Sleeping(), _meta())
    try:
        with RemotePolicy(serving.address) as remote:
            obs = {"ee_pos": np.full((1, 2, 2), 0.4, np.float32), "cube_pose": np.full((1, 2, 3), 0.3, np.float32)}
            assert remote.last_server_ms is None
            t = time.perf_counter()
            remote.predict_chunk(obs, steps=1)
            round_trip = 1000 * (time.perf_counter() - t)
            assert 30.0 <= remote.last_server_ms <= round_trip
    finally:
        serving.close()
