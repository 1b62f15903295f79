"""scripts/render_results.py: rendered tables equal their results files, hand edits are caught."""

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("render_results", ROOT / "scripts" / "render_results.py")
render = importlib.util.module_from_spec(spec)
spec.loader.exec_module(render)


def _copy(tmp_path) -> Path:
    dst = tmp_path / "repo"
    shutil.copytree(ROOT / "docs", dst / "docs")
    shutil.copytree(ROOT / "benchmarks" / "results", dst / "benchmarks" / "results")
    shutil.copy(ROOT / "README.md", dst / "README.md")
    return dst


def test_the_repository_s_tables_equal_their_files(capsys):
    assert render.main(["--check"]) == 0
    out = capsys.readouterr().out
    assert int(out.split()[0]) >= 1 and " 0 differ" in out


def test_a_table_edited_by_hand_fails_the_check_and_is_rendered_back(tmp_path, capsys):
    repo = _copy(tmp_path)
    doc = repo / "docs" / "policy.md"
    before = doc.read_text()
    assert "| rel-x0 | 3 | 48.5, 44.0, 50.5 |" in before
    doc.write_text(before.replace("| rel-x0 | 3 | 48.5, 44.0, 50.5 |", "| rel-x0 | 3 | 58.5, 44.0, 50.5 |", 1))
    assert render.main(["--check"], root=repo) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["docs/policy.md: table 'defaults-ablation' differs from its results file"]
    assert render.main([], root=repo) == 0 and doc.read_text() == before
    assert render.main(["--check"], root=repo) == 0


def test_a_changed_results_file_changes_the_table(tmp_path):
    import json
    repo = _copy(tmp_path)
    path = repo / "benchmarks" / "results" / "defaults_ablation.json"
    d = json.loads(path.read_text())
    d["rows"][0]["per_seed"]["0"] = 0.255
    path.write_text(json.dumps(d))
    assert render.main(["--check"], root=repo) == 1


def test_unknown_blocks_and_missing_files_are_errors(tmp_path):
    repo = _copy(tmp_path)
    (repo / "docs" / "x.md").write_text("<!-- render: nope -->\n| a |\n<!-- /render -->\n")
    with pytest.raises(SystemExit, match="unknown rendered block 'nope'"):
        render.main(["--check"], root=repo)
    (repo / "docs" / "x.md").unlink()
    (repo / "benchmarks" / "results" / "defaults_ablation.json").unlink()
    with pytest.raises(SystemExit, match="defaults_ablation.json is missing"):
        render.main(["--check"], root=repo)


def test_table_5_5_reads_the_default_execution_from_the_spread_steps():
    ev = {"tc-rtx-sync": {"a": 1}, "tc-rtx-async": {"a": 2}, "tc-rtx-async-spread": {"a": 3},
          "tc-rtx-async-spread-rest": {"b": 4}, "tc-cpu-async": {"a": 5}}
    assert render._t55_mode(ev, "async") == {"a": 3, "b": 4}        # the default: spread, merged over steps
    assert render._t55_mode(ev, "async-one") == {"a": 2}              # the correction on one action
    assert render._t55_mode(ev, "async-one", "cpu") == {"a": 5}
    assert render._t55_mode(ev, "async", "cpu") == {} and render._t55_mode(ev, "rtc") == {}
    ev["tc-cpu-async-spread"] = {"a": 6}
    assert render._t55_mode(ev, "async", "cpu") == {"a": 6}


def test_table_5_5_kept_is_each_student_over_its_own_seed_s_teacher():
    def r(rate, **kw):
        return {"success_rate": rate, **kw}
    evs = {0: {"tc-free": {"teacher-K10-no-latency": r(0.8)},
               "tc-free-students": {"s-1-step-no-latency": r(0.76, distill_seconds=30.0, train_seconds=300.0)}},
           1: {"tc-free": {"teacher-K10-no-latency": r(0.5)},
               "tc-free-students": {"s-1-step-no-latency": r(0.5, distill_seconds=60.0, train_seconds=300.0)}}}
    rows = render._t55_kept(evs)
    assert rows[-2] == "| s-1-step | 76.0 (95 %) | 50.0 (100 %) | 98 % | 10 %, 20 % |"
    assert render._t55_kept({0: {"tc-free": {}}}) == []


def test_quality_tables_come_from_a_study_that_matches_its_inputs(tmp_path):
    import json
    from test_quality_study import _results, _scores
    from dpkit.data.quality.study import load, study
    res = tmp_path / "benchmarks" / "results"
    res.mkdir(parents=True)
    rates = {f"s{i}": 0.1 + 0.1 * i for i in range(8)}
    files = [_results(res / f"q{s}.json", s, rates, _scores()) for s in (0, 1)]
    d = study(load(files), draws=500)
    d["inputs"] = [str(f.relative_to(tmp_path)) for f in files]
    d["command"] = "python benchmarks/quality_vs_success.py ..."
    (res / "quality_vs_success.json").write_text(json.dumps(d))
    table = render.quality_stores(tmp_path)
    assert table.splitlines()[2].startswith("| s7 | 93 | 70.0 | 65.0 | 50.0 |")            # best first
    assert "80.0 ± 0.0 (80.0, 80.0)" in table and "2 × 100 ep." in table
    corr = render.quality_correlations(tmp_path)
    assert "| smoothness | +1.00 |" in corr and "| diversity | undefined (one value) |" in corr
    _results(files[1], 1, {**rates, "s0": 0.9}, _scores())                 # an input changed after the study
    with pytest.raises(SystemExit, match="differs from its inputs"):
        render.quality_stores(tmp_path)


def test_table_5_2_pools_the_training_seeds_and_pairs_each_seed(tmp_path):
    import json
    res = tmp_path / "benchmarks" / "results"
    res.mkdir(parents=True)
    scores = {n: {"episodes": 199, "smoothness": sm, "coverage": 100.0, "diversity": 66.0, "error_handling": 25.0}
              for n, sm in (("smooth", 70.3), ("grid", 32.9))}
    for seed, (a, b) in enumerate(((6, 8), (7, 9))):
        pols = [{"name": n, "successes": k, "episodes": 10, "success_rate": k / 10,
                 "episode_success": "1" * k + "0" * (10 - k)} for n, k in (("smooth", a), ("grid", b))]
        doc = {"vars": {"seed": seed}, "scores": {"scores": scores}, "evaluations": {"k10": {"policies": pols}}}
        (res / ("table-5.2-small.json" if seed == 0 else f"table-5.2-small-seed{seed}.json")).write_text(json.dumps(doc))
    table = render.table_5_2(tmp_path)
    assert "| success at K = 10, mean ± sd of 2 training seeds (0, 1) | 65.0 ± 7.1 (60.0, 70.0) | 85.0 ± 7.1 (80.0, 90.0) |" in table
    assert "| pooled (2 × 10 ep.) | 65.0 [" in table and "| smoothness | 70.3 | 32.9 | 63.2 / 53.8 |" in table
    assert "| paired p (McNemar, per seed) | 0.5, 0.5 |" in table
    assert "| episodes won alone, all seeds paired (McNemar p = 0.12) | 0 | 4 | – |" in table


def test_table_5_1_pairs_rgb_and_segmentation_and_the_claim_moves_to_it(tmp_path):
    import json
    root = _copy(tmp_path)
    res = root / "benchmarks" / "results"
    for published in res.glob("table-5.1-defaults-small*.json"):       # start from none published
        published.unlink()
    with pytest.raises(SystemExit, match="table-5.1-defaults-small.json is missing"):
        render.table_5_1(root)
    before = next(line for line in render.claims(root).splitlines() if "in distribution (Table 5.1)" in line)
    assert "ε, relative actions" in before                               # the colour-shift run until then
    def publish(seed, a, b):
        pols = [{"name": n, "successes": k, "episodes": 10, "success_rate": k / 10, "train_seconds": 3000.0 + seed,
                 "episode_success": "1" * k + "0" * (10 - k)} for n, k in (("RGB-K10", a), ("segmentation-K10", b))]
        doc = {"vars": {"seed": seed}, "evaluations": {"k10": {"policies": pols}}}
        (res / ("table-5.1-defaults-small.json" if seed == 0 else f"table-5.1-defaults-small-seed{seed}.json")
         ).write_text(json.dumps(doc))
    publish(0, 6, 8)
    publish(1, 7, 10)
    table = render.table_5_1(root)
    assert "| success at K = 10, mean ± sd of 2 training seeds (0, 1) | 65.0 ± 7.1 (60.0, 70.0) | 90.0 ± 14.1 (80.0, 100.0) |" in table
    assert "| episodes won alone, all seeds paired (McNemar p = 0.062) | 0 | 5 | – |" in table
    assert "| training time per seed (s) | 3000, 3001 | 3000, 3001 | – |" in table
    row = next(line for line in render.claims(root).splitlines() if "in distribution (Table 5.1)" in line)
    assert "90.0 ± 14.1 % vs 65.0 ± 7.1 %" in row and "| 2 | current defaults | yes: level within the noise |" in row
    rows = [line for line in render.claims(root).splitlines() if "in distribution (Table 5.1)" in line]
    assert len(rows) == 2 and "ε, relative actions" in rows[1]          # the 3-seed row stays beside 2 seeds
    publish(2, 7, 7)
    rows = [line for line in render.claims(root).splitlines() if "in distribution (Table 5.1)" in line]
    assert len(rows) == 1 and "| 3 | current defaults |" in rows[0]      # ... and goes once 3 seeds stand


def test_the_rgb_goal_reads_each_seeds_rgb_policy_of_table_5_1_and_judges_it(tmp_path):
    import json
    res = tmp_path / "benchmarks" / "results"
    res.mkdir(parents=True)
    with pytest.raises(SystemExit, match="table-5.1-defaults-small.json is missing"):
        render.rgb_goal(tmp_path)

    def publish(seed, k, seconds):
        fails = 10 - k          # one near miss, then one left the cube, the rest still pushing
        modes = {"untouched": 0, "near miss": min(fails, 1), "overshot": 0, "left the cube": int(fails >= 2),
                 "stuck at the cube": 0, "still pushing": max(fails - 2, 0), "crashed": 0}
        pols = [{"name": n, "successes": k, "episodes": 10, "success_rate": k / 10, "ci95": [0.5, 0.95],
                 "train_seconds": seconds, "episode_success": "1" * k + "0" * (10 - k),
                 "failure_modes": {"counts": modes, "failures": 10 - k}} for n in ("RGB-K10", "segmentation-K10")]
        name = "table-5.1-defaults-small.json" if seed == 0 else f"table-5.1-defaults-small-seed{seed}.json"
        (res / name).write_text(json.dumps({"vars": {"seed": seed}, "evaluations": {"k10": {"policies": pols}}}))
    publish(0, 9, 3000.0)
    table = render.rgb_goal(tmp_path)
    assert "| 0 | 90.0 [50.0, 95.0] | 50.0 | 1 | 0 / 1 / 0 / 0 |" in table
    assert "at least 2 training seeds: missed (1 seed, lowest 90.0 %)" in table     # one seed is not enough
    publish(1, 6, 3700.0)
    table = render.rgb_goal(tmp_path)
    assert "| 1 | 60.0 [50.0, 95.0] | 61.7 | 4 | 2 / 1 / 0 / 1 |" in table
    assert "| mean ± sd; pooled | 75.0 ± 21.2 (90.0, 60.0); 75.0 [" in table
    assert "missed (2 seeds, lowest 60.0 %); training ≤ 60 min: missed (longest 61.7 min)." in table
    publish(1, 9, 3500.0)
    assert "met (2 seeds, lowest 90.0 %); training ≤ 60 min: met (longest 58.3 min)." in render.rgb_goal(tmp_path)


def test_table_5_4_keeps_each_student_over_its_own_teacher_and_checks_the_goals(tmp_path):
    import json
    res = tmp_path / "benchmarks" / "results"
    res.mkdir(parents=True)

    def pol(name, k, distill=None):
        return {"name": name, "successes": k, "episodes": 10, "success_rate": k / 10,
                "ci95": [0.0, 1.0], "episode_success": "1" * k + "0" * (10 - k), "train_seconds": 1000.0,
                **({"distill_seconds": distill} if distill else {})}
    for seed, (teacher, k2, k1) in enumerate(((10, 10, 9), (8, 8, 8))):
        evs = {"k10": {"policies": [pol("teacher-K10", teacher)]},
               "k-student": {"policies": [pol("student-K2", k2, 50.0), pol("student-K1", k1, 120.0 if seed else 50.0)]}}
        doc = {"vars": {"seed": seed}, "evaluations": evs}
        (res / ("table-5.4-defaults-small.json" if seed == 0 else f"table-5.4-defaults-small-seed{seed}.json")
         ).write_text(json.dumps(doc))
    table = render.table_5_4(tmp_path)
    assert "| teacher | 10 | 100.0 | 80.0 | 90.0 ± 14.1 | – | 90.0 [" in table
    assert "| 1 | 90.0 (90 %) | 80.0 (100 %) | 85.0 ± 7.1 | 95 % |" in table
    assert "| – | 5.0 %, 12.0 % | – |" in table                            # no undistilled row to pair with
    assert "| original (undistilled) |" not in table                      # rows no file has are left out
    assert "student at K = 2 ≥ 97 % of its teacher on every seed: **met** (100.0 %, 100.0 %)" in table
    assert "student at K = 1 ≥ 95 % of its teacher on every seed: **missed** (90.0 %, 100.0 %)" in table
    assert "≤ 10 % of its teacher's training time: **missed** (5.0 %, 12.0 %)" in table
    (res / "table-5.4-defaults-small.json").unlink()
    (res / "table-5.4-defaults-small-seed1.json").unlink()
    with pytest.raises(SystemExit, match="table-5.4-defaults-small.json is missing"):
        render.table_5_4(tmp_path)


def test_the_claims_table_judges_each_claim_by_its_rule_from_the_files(tmp_path):
    import json
    root = _copy(tmp_path)
    table = render.claims(root)
    assert table.startswith("| claim (seed) | seed | ours | seeds | recipe | agrees? |")
    row = next(line for line in table.splitlines() if "good (`smooth`) data" in line)
    path = root / "benchmarks" / "results" / "table-5.2-small.json"
    doc = json.loads(path.read_text())
    grid = next(p for p in doc["evaluations"]["k10"]["policies"] if p["name"] == "grid")
    grid["episode_success"] = "0" * len(grid["episode_success"])         # the bad data's policy never succeeds
    grid["success_rate"] = 0.0
    path.write_text(json.dumps(doc))
    for f in path.parent.glob("table-5.2-small-seed*.json"):
        f.unlink()
    again = next(line for line in render.claims(root).splitlines() if "good (`smooth`) data" in line)
    assert again != row and again.endswith("| 1 | current defaults | yes |") and "vs 0.0 %" in again
    grid["episode_success"] = "1" * len(grid["episode_success"])          # ... or always does
    grid["success_rate"] = 1.0
    path.write_text(json.dumps(doc))
    flipped = next(line for line in render.claims(root).splitlines() if "good (`smooth`) data" in line)
    assert flipped.endswith("| **no**: the other way round |")
