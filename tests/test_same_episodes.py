"""scripts/same_episodes.py: evaluations compared episode by episode, timing aside."""

import json

from conftest import load_repo_script


def _write(root, name, records):
    d = root / name
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))


def test_same_episodes_ignores_timing_and_finds_a_changed_episode(tmp_path):
    mod = load_repo_script("scripts/same_episodes.py")
    ep = [{"episode": i, "seed": 10 + i, "success": i == 0, "final_dist": 0.1 * i, "wall_time": 1.0 + i,
           "latencies_ms": [3.0], "calls": [{"latency_s": 0.1, "steps": 1}]} for i in range(3)]
    _write(tmp_path / "a", "p", ep)
    _write(tmp_path / "b", "p", [{**e, "wall_time": 9.0, "latencies_ms": [1.0],
                                  "calls": [{"latency_s": 0.5, "steps": 1}]} for e in ep])
    assert mod.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    _write(tmp_path / "c", "p", [ep[0], {**ep[1], "final_dist": 0.11}, ep[2]])
    out = tmp_path / "r.json"
    assert mod.main([str(tmp_path / "a"), str(tmp_path / "c"), "--out", str(out)]) == 1
    assert json.loads(out.read_text())["policies"][0]["differ"] == [1]
