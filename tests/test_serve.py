"""The policy server and RemotePolicy (docs/policy-server.md), on loopback only."""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import torch

from conftest import run_cli
from dpkit.config import DpkitError, from_dict, parse_args, to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.eval.config import EvalConfig
from dpkit.factory import checkpoint_fingerprint, load_policy
from dpkit.policy.checkpoint import read_meta
from dpkit.policy.config import PolicyConfig
from dpkit.policy.diffusion_policy import DiffusionPolicy
from dpkit.policy.normalizer import Normalizer
from dpkit.serve import protocol
from dpkit.serve.protocol import PROTOCOL, decode, encode, generator_for
from dpkit.serve.remote import Client, RemotePolicy
from dpkit.serve.server import PolicyServer, describe

zmq = pytest.importorskip("zmq")

STATS = {"ee_pos": {"min": [0.15, -0.45], "max": [0.75, 0.45]},
         "cube_pose": {"min": [0.28, -0.35, -1.0, -1.0], "max": [0.4, 0.35, 1.0, 1.0]},
         "action": {"min": [0.15, -0.45], "max": [0.75, 0.45]}}
MAX_BATCH, MAX_BYTES = 16, 2 * 2 ** 20          # the test server's limits (small, so cheap to exceed)


def make_checkpoint(path, obs=("state",), image_size=32):
    """A tiny untrained diffusion policy (random weights) saved as a checkpoint: enough
    for the server, whose tests are about transport and noise, not success."""
    cfg = from_dict(PolicyConfig, {"obs": list(obs), "unet": {"down_dims": [16, 32], "step_embed_dim": 16},
                                   "encoder": {"widths": [8, 8, 16, 16], "crop": 28, "keypoints": 4,
                                               "feature_dim": 8, "group_size": 8},
                                   "diffusion": {"inference_steps": 2}})
    torch.manual_seed(0)
    env = to_dict(PushCubeConfig(image_size=image_size, obs=["state"] + [o for o in obs if o != "state"],
                                 action_mode="ee_abs"))
    policy = DiffusionPolicy.build(cfg, 6, 2, Normalizer(STATS), {"env_config": env, "action_mode": "ee_abs"})
    return policy.save(path)


def obs_batch(b, rng, image=False):
    out = {"ee_pos": rng.uniform(0.2, 0.6, (b, 2, 2)).astype(np.float32),
           "cube_pose": rng.uniform(0.0, 0.4, (b, 2, 3))}             # float64, as the env gives it
    if image:
        out["rgb"] = rng.integers(0, 256, (b, 2, 32, 32, 3), dtype=np.uint8)
    return out


class Served:
    """A PolicyServer of a checkpoint in a thread of this process."""

    def __init__(self, ckpt, **kw):
        self.policy = load_policy(ckpt)
        self.server = PolicyServer(self.policy, describe(ckpt, self.policy, read_meta(ckpt)), port=0, **kw)
        self.address = self.server.address
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve_forever, args=(self.stop,), daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.server.close()


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("serve") / "state")


@pytest.fixture(scope="module")
def server(ckpt):
    s = Served(ckpt, max_batch=MAX_BATCH, max_bytes=MAX_BYTES)
    yield s
    s.close()


def raw(address, frames, timeout_ms=10000):
    """One request on a fresh REQ socket: the reply's (header, arrays)."""
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.RCVTIMEO, timeout_ms)
    s.connect(address)
    try:
        s.send_multipart(frames)
        return decode(s.recv_multipart())
    finally:
        s.close()


def predict_frames(obs, **header):
    return encode({"type": "predict", "protocol": PROTOCOL, **header}, {f"obs.{k}": v for k, v in obs.items()})


def alive(address):
    head, _ = raw(address, encode({"type": "ping", "protocol": PROTOCOL}))
    return head["type"] == "pong"


# ---------------------------------------------------------------- handshake
def test_hello_describes_the_policy_and_its_checkpoint(server, ckpt):
    with RemotePolicy(server.address) as remote:
        local = server.policy
        for name in ("n_obs_steps", "horizon", "n_action_steps", "action_dim", "default_steps", "obs_keys",
                     "image_keys"):
            assert getattr(remote, name) == getattr(local, name), name
        d = remote.description
        assert d["obs_shapes"] == {"ee_pos": [2], "cube_pose": [3]}
        assert d["checkpoint_fingerprint"] == checkpoint_fingerprint(ckpt, read_meta(ckpt))
        assert remote.meta["env_config"] == read_meta(ckpt)["env_config"]
        assert remote.meta["action_mode"] == "ee_abs"
        assert remote.hello["protocol"] == PROTOCOL and remote.hello["dpkit"]
        assert remote.hello["limits"] == {"max_batch": MAX_BATCH, "max_bytes": MAX_BYTES,
                                          "max_steps": protocol.MAX_STEPS}
        assert remote.noise == "state"


def test_a_protocol_version_mismatch_is_refused_in_one_line(server, monkeypatch):
    head, _ = raw(server.address, encode({"type": "hello", "protocol": PROTOCOL + 1}))
    assert head["type"] == "error" and head["code"] == "protocol" and head["ok"] is False
    monkeypatch.setattr("dpkit.serve.remote.PROTOCOL", PROTOCOL + 1)      # a client of another version
    with pytest.raises(DpkitError, match=f"protocol version {PROTOCOL + 1} is not served") as info:
        RemotePolicy(server.address)
    assert "\n" not in str(info.value)
    assert alive(server.address)


# ---------------------------------------------------------------- same actions as in-process
def test_remote_actions_equal_local_ones_with_the_same_noise(server):
    rng = np.random.default_rng(0)
    local = server.policy
    with RemotePolicy(server.address) as remote:
        ga = [torch.Generator().manual_seed(s) for s in (3, 4, 5)]
        gb = [torch.Generator().manual_seed(s) for s in (3, 4, 5)]
        for _ in range(3):            # the generators' states come back: later calls match too
            obs = obs_batch(3, rng)
            a = remote.predict_chunk(obs, steps=2, generators=ga)
            b = local.predict_chunk(obs, steps=2, generators=gb)
            assert a.dtype == np.float32 and a.shape == (3, 16, 2)
            assert np.array_equal(a, b)
            assert all(torch.equal(x.get_state(), y.get_state()) for x, y in zip(ga, gb))
        assert remote.last_info == {"steps": 2, "nfe": 2}
    # Integer seeds (clients without torch): the server's generator_for(seed) per row.
    obs = obs_batch(2, rng)
    head, out = raw(server.address, predict_frames(obs, steps=2, seeds=[11, 2 ** 62]))
    want = local.predict_chunk(obs, steps=2, generators=[generator_for(11), generator_for(2 ** 62)])
    assert head["type"] == "predict" and np.array_equal(out["actions"], want)
    assert head["info"] == {"steps": 2, "nfe": 2}
    again = raw(server.address, predict_frames(obs, steps=2, seeds=[11, 2 ** 62]))[1]["actions"]
    assert np.array_equal(again, want)
    # RemotePolicy in seed mode: other noise than in-process, but reproducible.
    with RemotePolicy(server.address, noise="seed") as remote:
        runs = [remote.predict_chunk(obs, generators=[torch.Generator().manual_seed(s) for s in (1, 2)])
                for _ in range(2)]
        assert np.array_equal(*runs)


def test_image_policies_are_served_too(tmp_path):
    ck = make_checkpoint(tmp_path / "rgb", obs=("state", "rgb"))
    s = Served(ck)
    try:
        rng = np.random.default_rng(1)
        obs = obs_batch(2, rng, image=True)
        with RemotePolicy(s.address) as remote:
            assert remote.image_keys == ("rgb",) and remote.description["obs_shapes"]["rgb"] == [32, 32, 3]
            ga = [torch.Generator().manual_seed(s) for s in (1, 2)]
            gb = [torch.Generator().manual_seed(s) for s in (1, 2)]
            assert np.array_equal(remote.predict_chunk(obs, generators=ga), s.policy.predict_chunk(obs, generators=gb))
        bad = dict(obs, rgb=obs["rgb"][:, :, :30])            # another image size
        head, _ = raw(s.address, predict_frames(bad))
        assert head["code"] == "bad_request" and "'rgb' has shape [2, 2, 30, 32, 3]" in head["error"]
        head, _ = raw(s.address, predict_frames(dict(obs, rgb=obs["rgb"].astype(np.float32))))
        assert head["code"] == "bad_request" and "uint8" in head["error"]
    finally:
        s.close()


# ---------------------------------------------------------------- refusals
def _bad_requests(rng):
    obs = obs_batch(2, rng)
    good = predict_frames(obs)
    header = json.loads(good[0])
    big = np.zeros(MAX_BYTES // 8 // 2 + 1000)          # two of these: above the limit, each frame below it

    def with_header(**change):
        return [json.dumps({**header, **change}).encode()] + good[1:]

    yield "bad_message", [b"\xff{not json"]
    yield "bad_message", [b"[1, 2]"]
    yield "bad_message", good[:-1]                                   # a buffer short
    yield "protocol", [json.dumps({"type": "hello"}).encode()]
    yield "unknown_type", [json.dumps({"type": "train", "protocol": PROTOCOL}).encode()]
    specs = [dict(a) for a in header["arrays"]]
    specs[0]["dtype"] = "float16"
    yield "bad_array", with_header(arrays=specs)
    specs = [dict(a) for a in header["arrays"]]
    specs[0]["shape"] = [2, 2, 3]                                    # byte count does not match
    yield "bad_array", with_header(arrays=specs)
    specs = [dict(a) for a in header["arrays"]]
    specs[0]["shape"] = [2, -2, 2]
    yield "bad_array", with_header(arrays=specs)
    yield "bad_request", predict_frames({"ee_pos": obs["ee_pos"]})                  # cube_pose missing
    yield "bad_request", predict_frames(dict(obs, ee_pos=np.zeros((2, 3, 2), np.float32)))   # 3 obs steps
    yield "bad_request", predict_frames(dict(obs, cube_pose=np.zeros((2, 2, 4))))            # 4 values a step
    yield "bad_request", predict_frames(dict(obs, cube_pose=np.zeros((3, 2, 3))))            # rows differ
    yield "bad_request", predict_frames(dict(obs, ee_pos=np.zeros((2, 2, 2), bool)))
    yield "bad_request", predict_frames(obs, steps=0)
    yield "bad_request", predict_frames(obs, steps="10")
    yield "bad_request", predict_frames(obs, seeds=[1])
    yield "bad_request", predict_frames(obs, seeds=[1, True])
    yield "bad_request", encode({"type": "predict", "protocol": PROTOCOL},
                                {**{f"obs.{k}": v for k, v in obs.items()}, "rng_state": np.zeros((2, 7), np.uint8)})
    yield "bad_request", encode({"type": "predict", "protocol": PROTOCOL},
                                {**{f"obs.{k}": v for k, v in obs.items()}, "noise": np.zeros(3)})
    yield "too_large", predict_frames(obs_batch(MAX_BATCH + 1, rng))
    yield "too_large", encode({"type": "predict", "protocol": PROTOCOL},
                              {**{f"obs.{k}": v for k, v in obs.items()}, "obs.a": big, "obs.b": big})


def test_bad_requests_get_error_replies_and_the_server_goes_on(server):
    rng = np.random.default_rng(2)
    errors = server.server.errors
    n = 0
    for code, frames in _bad_requests(rng):
        head, arrays = raw(server.address, frames)
        assert head["type"] == "error" and head["code"] == code, (code, head)
        assert head["error"] and "\n" not in head["error"] and arrays == {}
        assert alive(server.address)
        n += 1
    assert server.server.errors - errors == n
    # A frame above the limit is not read at all: ZeroMQ drops that connection, the
    # client times out in one line; the server serves the next client.
    client = Client(server.address, timeout_s=1.0)
    with pytest.raises(DpkitError, match="no reply from the policy server .* within 1 s"):
        client.request({"type": "ping"}, {"x": np.zeros(MAX_BYTES // 8 + 1000)})
    client.close()
    with RemotePolicy(server.address) as remote:
        assert remote.predict_chunk(obs_batch(1, rng)).shape == (1, 16, 2)


def test_a_client_that_leaves_mid_request_does_not_wedge_the_server(server):
    rng = np.random.default_rng(3)
    ctx = zmq.Context.instance()
    for kind in (zmq.REQ, zmq.DEALER):
        s = ctx.socket(kind)
        s.setsockopt(zmq.LINGER, 1000)        # the request leaves before the socket closes
        s.connect(server.address)
        frames = predict_frames(obs_batch(4, rng), steps=2)
        s.send_multipart(frames if kind == zmq.REQ else [b""] + frames)
        s.close()                              # gone before the reply
    time.sleep(0.3)
    with RemotePolicy(server.address) as remote:
        assert remote.predict_chunk(obs_batch(1, rng)).shape == (1, 16, 2)
    # A DEALER peer with a request id and no envelope delimiter is answered too.
    s = ctx.socket(zmq.DEALER)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.RCVTIMEO, 10000)
    s.connect(server.address)
    s.send_multipart(encode({"type": "ping", "protocol": PROTOCOL, "id": 7}))
    head, _ = decode(s.recv_multipart())
    s.close()
    assert head == {"type": "pong", "ok": True, "protocol": PROTOCOL, "id": 7, "arrays": []}


def test_no_server_is_a_one_line_timeout():
    s = zmq.Context.instance().socket(zmq.REP)
    port = s.bind_to_random_port("tcp://127.0.0.1")
    s.close()                                  # a free port with nothing behind it
    t = time.perf_counter()
    with pytest.raises(DpkitError, match=r"no reply from the policy server at tcp://127.0.0.1:\d+ within 0.3 s"):
        RemotePolicy(f"127.0.0.1:{port}", timeout_s=0.3)
    assert time.perf_counter() - t < 5


def test_eval_options_for_remote_policies():
    cfg = parse_args(EvalConfig, ["--remote", "127.0.0.1:5555", "--remote", "tcp://localhost:6000", "--out", "x"])
    assert cfg.remote == ["127.0.0.1:5555", "tcp://localhost:6000"]
    assert parse_args(EvalConfig, ["--remote", "a:1,b:2", "--out", "x"]).remote == ["a:1", "b:2"]
    with pytest.raises(DpkitError, match="HOST:PORT, got 'nowhere'"):
        EvalConfig(remote=["nowhere"], out="x").validate()
    with pytest.raises(DpkitError, match="--sampler applies to checkpoints"):
        EvalConfig(remote=["a:1"], sampler="ddpm", out="x").validate()
    with pytest.raises(DpkitError, match="at least one checkpoint or --remote"):
        EvalConfig(out="x").validate()


def test_the_documented_client_works(server):
    """The 30-line client of docs/policy-server.md, run as it stands (with only pyzmq and
    numpy imported) against the test server."""
    from pathlib import Path
    doc = (Path(__file__).parents[1] / "docs" / "policy-server.md").read_text()
    code = doc.split("## A client in 30 lines")[1].split("```python\n")[1].split("```")[0]
    assert len(code.strip().splitlines()) <= 31
    code = code.replace("tcp://127.0.0.1:5555", server.address)
    check = "\nimport sys\nassert not any(m.startswith(('dpkit', 'torch')) for m in sys.modules), 'imports more'\n"
    out = subprocess.run([sys.executable, "-c", code + check], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "'nfe': 2" in out.stdout and out.stdout.count("[") >= 8


# ---------------------------------------------------------------- the command line, end to end
def start_server(ckpt, *extra):
    """``dpkit serve CKPT --port 0`` in a subprocess: (process, HOST:PORT)."""
    proc = subprocess.Popen([sys.executable, "-m", "dpkit", "serve", str(ckpt), "--port", "0", "--threads", "1",
                             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": "1", "PYTHONFAULTHANDLER": "1"},
                            # Ctrl-C reaches the server however the tests were started: a shell's
                            # background job (`bash scripts/test.sh &`) ignores SIGINT, and its
                            # children inherit that, so the stop below would never come
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    line = proc.stdout.readline()
    assert line.startswith(f"serving {ckpt} on tcp://127.0.0.1:") and line.rstrip().endswith(
        f"(protocol {PROTOCOL})"), line + proc.stderr.read()
    return proc, line.split("tcp://")[1].split()[0]


def stop_server(proc, sig=signal.SIGINT):
    proc.send_signal(sig)                          # Ctrl-C (or SIGTERM): a clean stop
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:              # say what the server was doing, then end it
        proc.send_signal(signal.SIGABRT)           # PYTHONFAULTHANDLER: every thread's traceback
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        raise AssertionError(f"dpkit serve did not stop within 20 s of {sig!r}; its stderr:\n{err}") from None
    assert proc.returncode == 0 and "stopped" in err, err


def _episodes(out, name):
    keys = ("episode", "seed", "success", "steps", "final_dist", "trajectory", "nfe", "calls")
    rows = [json.loads(line) for line in (out / name / "episodes.jsonl").read_text().splitlines()]
    return {r["episode"]: {k: r.get(k) for k in keys} for r in rows}


@pytest.mark.slow
def test_eval_remote_gives_the_episodes_of_eval_ckpt(ckpt, tmp_path, capsys):
    proc, address = start_server(ckpt)
    try:
        common = ["--episodes", "3", "--group", "2", "--steps", "2", "--progress", "false", "--plots", "false"]
        code, _, err = run_cli(["eval", str(ckpt), "--workers", "0", "--out", str(tmp_path / "local"),
                                "--names", "p", *common], capsys)
        assert code == 0, err
        code, out, err = run_cli(["eval", "--remote", address, "--workers", "1", "--out", str(tmp_path / "remote"),
                                  *common], capsys)
        assert code == 0, err
        host, port = address.split(":")
        name = f"remote-{host}-{port}-k2"
        assert name in out
        remote = _episodes(tmp_path / "remote", name)
        assert remote == _episodes(tmp_path / "local", "p")             # the very same rollouts
        summary = json.loads((tmp_path / "remote" / "summary.json").read_text())["policies"][0]
        assert summary["checkpoint"] == f"tcp://{address}" and summary["served"]["checkpoint"] == str(ckpt)
        assert summary["checkpoint_fingerprint"] == checkpoint_fingerprint(ckpt, read_meta(ckpt))
        assert summary["checkpoint_mb"] > 0
        # Resume keys on the server's fingerprint: the same served checkpoint runs nothing again.
        before = (tmp_path / "remote" / name / "episodes.jsonl").read_text()
        code, out, err = run_cli(["eval", "--remote", address, "--workers", "0", "--out", str(tmp_path / "remote"),
                                  *common], capsys)
        assert code == 0, err
        assert (tmp_path / "remote" / name / "episodes.jsonl").read_text() == before and "run again" not in out
    finally:
        stop_server(proc)


@pytest.mark.slow
def test_server_memory_is_flat_over_10000_calls(ckpt):
    proc, address = start_server(ckpt)
    rng = np.random.default_rng(4)

    def rss_mib():
        for line in open(f"/proc/{proc.pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024

    try:
        with RemotePolicy(address) as remote:
            obs = obs_batch(1, rng)
            gens = [torch.Generator().manual_seed(0)]
            rss = {}
            for i in range(1, 10001):
                remote.predict_chunk(obs, steps=1, generators=gens)
                if i in (1000, 10000):
                    rss[i] = rss_mib()
        print(f"server VmRSS after 1000 and 10000 calls: {rss[1000]:.1f} and {rss[10000]:.1f} MiB")
        assert rss[10000] - rss[1000] < 20, rss
    finally:
        stop_server(proc, signal.SIGTERM)


def test_serve_command_line_errors(capsys, tmp_path):
    code, _, err = run_cli(["serve"], capsys)
    assert code == 2 and "serve needs a checkpoint" in err
    code, _, err = run_cli(["serve", str(tmp_path), "--port", "70000"], capsys)
    assert code == 2 and "port must be in 0..65535" in err
    code, _, err = run_cli(["serve", str(tmp_path)], capsys)
    assert code == 2 and "no policy checkpoint" in err and len(err.strip().splitlines()) == 1
