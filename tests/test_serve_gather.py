"""A policy server that answers several waiting predict requests with one policy call, and
the evaluation's shared policy built on it (--shared_policy)."""

import json
import threading
import time

import numpy as np
import pytest
import torch

from conftest import run_cli
from dpkit.factory import load_policy
from dpkit.policy.checkpoint import read_meta
from dpkit.serve.protocol import PROTOCOL, decode, encode
from dpkit.serve.server import PolicyServer, describe
from test_serve import make_checkpoint, obs_batch, predict_frames

zmq = pytest.importorskip("zmq")


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    return make_checkpoint(tmp_path_factory.mktemp("gather") / "state")


class Counting:
    """A policy that counts its predict_chunk calls and the rows of each."""

    def __init__(self, policy):
        self.policy, self.rows = policy, []

    def __getattr__(self, name):
        return getattr(self.policy, name)

    def predict_chunk(self, obs, steps=None, generators=None):
        self.rows.append(len(next(iter(obs.values()))))
        return self.policy.predict_chunk(obs, steps=steps, generators=generators)


def _send_all(address, requests):
    """Each request on its own REQ socket, all sent before any is answered."""
    ctx = zmq.Context.instance()
    socks = []
    for frames in requests:
        s = ctx.socket(zmq.REQ)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.RCVTIMEO, 10000)
        s.connect(address)
        s.send_multipart(frames)
        socks.append(s)
    return socks


def test_waiting_requests_are_answered_in_one_call_each_row_with_its_own_noise(ckpt):
    local = load_policy(ckpt)
    counting = Counting(load_policy(ckpt))
    server = PolicyServer(counting, describe(ckpt, local, read_meta(ckpt)), port=0, gather=8, gather_ms=50)
    rng = np.random.default_rng(0)
    obs = [obs_batch(b, rng) for b in (1, 3, 2, 2)]
    seeds = [[1], [2, 3, 4], [5, 6], [7, 8]]
    states = [torch.Generator().manual_seed(40 + i) for i in range(2)]
    requests = [predict_frames(obs[0], steps=2, seeds=seeds[0], id="a"),
                predict_frames(obs[1], steps=2, seeds=seeds[1], id="b"),
                # other steps: a call of its own
                predict_frames(obs[2], steps=1, seeds=seeds[2], id="c"),
                # generator states travel back too
                encode({"type": "predict", "protocol": PROTOCOL, "steps": 2, "id": "d"},
                       {"obs.ee_pos": obs[3]["ee_pos"], "obs.cube_pose": obs[3]["cube_pose"],
                        "rng_state": np.stack([g.get_state().numpy() for g in states])}),
                # a bad request among them gets its own error; the others are not held up
                encode({"type": "predict", "protocol": PROTOCOL, "id": "bad"}, {"obs.ee_pos": obs[0]["ee_pos"]})]
    socks = _send_all(server.address, requests)
    time.sleep(0.3)                     # all of them wait in the server's socket
    stop = threading.Event()
    thread = threading.Thread(target=server.serve_forever, args=(stop,), daemon=True)
    thread.start()
    try:
        replies = [decode(s.recv_multipart()) for s in socks]
    finally:
        stop.set()
        thread.join(5)
        server.close()
        for s in socks:
            s.close()
    heads = {h["id"]: (h, out) for h, out in replies}
    from dpkit.serve.protocol import generator_for
    for key, o, sd, steps in (("a", obs[0], seeds[0], 2), ("b", obs[1], seeds[1], 2), ("c", obs[2], seeds[2], 1)):
        head, out = heads[key]
        want = local.predict_chunk(o, steps=steps, generators=[generator_for(s) for s in sd])
        assert head["ok"] and head["info"] == {"steps": steps, "nfe": steps}
        assert np.abs(out["actions"] - want).max() < 1e-5, key
    gens = [torch.Generator().manual_seed(40 + i) for i in range(2)]
    want = local.predict_chunk(obs[3], steps=2, generators=gens)
    head, out = heads["d"]
    assert np.abs(out["actions"] - want).max() < 1e-5
    assert np.array_equal(out["rng_state"], np.stack([g.get_state().numpy() for g in gens]))
    assert not heads["bad"][0]["ok"] and "cube_pose" in heads["bad"][0]["error"]
    # a, b and d (steps 2) in one call of 6 rows; c alone
    assert sorted(counting.rows) == [2, 6] and server.gathered_rows == [6] and server.calls == 2
    # the gathered requests report the time of their one shared call
    assert heads["a"][0]["server_ms"] == heads["b"][0]["server_ms"] == heads["d"][0]["server_ms"] > 0
    assert heads["c"][0]["server_ms"] > 0
    assert server.requests == 5


def test_gather_options_are_checked(capsys, ckpt):
    code, _, err = run_cli(["serve", str(ckpt), "--port", "0", "--gather", "0"], capsys)
    assert code == 2 and "gather" in err
    code, _, err = run_cli(["eval", str(ckpt), "--out", str(ckpt.parent / "never"), "--shared_policy", "maybe"], capsys)
    assert code == 2 and "shared_policy" in err


def _rows(out, name):
    return [json.loads(x) for x in (out / name / "episodes.jsonl").read_text().splitlines()]


def test_eval_with_a_shared_policy_gives_the_episodes_of_per_worker_copies(ckpt, tmp_path, capsys):
    common = ["--episodes", "4", "--group", "1", "--workers", "2", "--steps", "2", "--progress", "false",
              "--plots", "false", "--names", "p", "--seed", "5"]
    for mode in ("off", "on"):
        code, _, err = run_cli(["eval", str(ckpt), "--out", str(tmp_path / mode), "--shared_policy", mode,
                                *common], capsys)
        assert code == 0, err
    off, on = sorted(_rows(tmp_path, "off/p"), key=lambda r: r["episode"]), \
        sorted(_rows(tmp_path, "on/p"), key=lambda r: r["episode"])
    # the same episodes up to the float rounding of a batch of two rows against two of one
    assert [r["success"] for r in off] == [r["success"] for r in on]
    assert np.allclose([r["final_dist"] for r in off], [r["final_dist"] for r in on], atol=1e-3)
    summary = json.loads((tmp_path / "on" / "summary.json").read_text())["policies"][0]
    shared = summary["shared_policy"]
    assert shared["requests"] >= sum(r["calls"] for r in on) and 0 < shared["calls"] <= shared["requests"]
    assert "shared_policy" not in json.loads((tmp_path / "off" / "summary.json").read_text())["policies"][0]
    assert summary["latency_batch1_ms"]["median"] > 0          # the policy's own, measured in this process


def test_shared_policy_on_refuses_rtc(ckpt, tmp_path, capsys):
    code, _, err = run_cli(["eval", str(ckpt), "--out", str(tmp_path / "e"), "--shared_policy", "on",
                            "--execution", "rtc"], capsys)
    assert code == 2 and "no guidance" in err
