"""The experiment runner: one recipe, record -> train -> distill -> eval -> report, resumable."""

import json

import pytest

from conftest import run_cli
from dpkit.config import DpkitError
from dpkit.experiment import ExperimentConfig, Runner, substitute

RECIPE = """
name: mini
sizes:
  tiny: {demos: 3, steps: 3, episodes: 2}
steps:
  - record: {name: demos, expert: smooth, episodes: "${demos}", workers: 1}
  - filter: {name: kept, data: demos, drop_worst: 1, by: smoothness}
  - train:
      name: teacher
      data: kept
      policy: {unet: {down_dims: [16, 32], step_embed_dim: 16}}
      train: {steps: "${steps}", warmup_steps: 1}
  - distill: {name: pd, teacher: teacher, method: progressive, start_steps: 2, steps_per_stage: 1}
  - adapt: {name: ad, policy: teacher, adaptive: {base_steps: 1, max_steps: 2}}
  - eval: {name: ev, checkpoints: ["teacher@2", pd, ad], episodes: "${episodes}", group: 2, workers: 1}
  - score: {name: sc, data: [demos, kept], no_figure: true}
  - report: {name: report, results: [ev]}
"""


def test_substitution_reads_values_as_yaml_and_never_runs_them():
    assert substitute({"a": "${n}", "b": "x-${n}"}, {"n": 3}) == {"a": 3, "b": "x-3"}
    assert substitute("${v}", {"v": "[1, 2]"}) == [1, 2]
    with pytest.raises(DpkitError, match="does not define"):
        substitute("${missing}", {})


@pytest.mark.slow
def test_recipe_runs_end_to_end_and_resumes(tmp_path, capsys):
    recipe = tmp_path / "mini.yaml"
    recipe.write_text(RECIPE)
    out = tmp_path / "run"
    code, text, err = run_cli(["experiment", str(recipe), "--size", "tiny", "--out", str(out),
                               "--progress", "false"], capsys)
    assert code == 0, err
    summary = json.loads((out / "ev" / "summary.json").read_text())
    assert [p["name"] for p in summary["policies"]] == ["teacher-k2", "pd", "ad"]
    assert summary["policies"][2]["kind"] == "adaptive"
    from dpkit.data.store import EpisodeStore
    assert EpisodeStore.open(out / "kept.zarr").n_episodes == 2             # the filter step dropped one
    assert (out / "report" / "report.html").is_file()
    log = json.loads((out / "experiment_log.json").read_text())
    assert [s["kind"] for s in log["steps"]] == ["record", "filter", "train", "distill", "adapt", "eval", "score",
                                                 "report"]
    # results.json: what the evaluation measured, episode by episode, with the step times
    res = json.loads((out / "results.json").read_text())
    assert res["format"] == "dpkit-experiment-results" and res["experiment"] == "mini" and res["size"] == "tiny"
    assert [s["name"] for s in res["steps"]] == [s["name"] for s in log["steps"]]
    ev = res["evaluations"]["ev"]
    assert [p["name"] for p in ev["policies"]] == ["teacher-k2", "pd", "ad"] and ev["episodes"] == 2
    for got, want in zip(ev["policies"], summary["policies"]):
        assert (got["successes"], got["success_rate"], got["ci95"]) == (want["successes"], want["success_rate"],
                                                                     want["ci95"])
        assert len(got["episode_success"]) == 2 and got["episode_success"].count("1") == got["successes"]
    assert res["versions"]["dpkit"] and "git_commit" in res
    # ... and each score step's dataset scores per store
    scores = json.loads((out / "sc" / "scores.json").read_text())["stores"]
    assert sorted(res["scores"]["sc"]) == ["demos", "kept"]
    for name in ("demos", "kept"):
        assert res["scores"]["sc"][name] == {"episodes": len(scores[name]["episodes"]),
                                             **scores[name]["dataset"]}
    assert res["scores"]["sc"]["kept"]["episodes"] == 2
    # A second run finds every output and skips the work.
    log2 = Runner(ExperimentConfig(recipe=str(recipe), size="tiny", out=str(out), progress=False)).run()
    assert [s["skipped"] for s in log2["steps"][:5]] == [True] * 5
    # --dry-run builds every step's config and runs nothing
    dry = Runner(ExperimentConfig(recipe=str(recipe), size="tiny", out=str(tmp_path / "dry"), dry_run=True)).run()
    assert [s["kind"] for s in dry["steps"]][1] == "filter" and not (tmp_path / "dry").exists()
    # --only runs that one step, reading the outputs of the steps before it.
    import shutil
    shutil.rmtree(out / "report")
    log3 = Runner(ExperimentConfig(recipe=str(recipe), size="tiny", out=str(out), progress=False, only="report")).run()
    assert [s["name"] for s in log3["steps"]] == ["report"] and (out / "report" / "report.html").is_file()
    log4 = Runner(ExperimentConfig(recipe=str(recipe), size="tiny", out=str(out), progress=False, until="pd")).run()
    assert [s["name"] for s in log4["steps"]] == ["demos", "kept", "teacher", "pd"]
    code, _, err = run_cli(["experiment", str(recipe), "--size", "tiny", "--out", str(out), "--only", "nope"], capsys)
    assert code == 2 and "--only nope: no step of that name" in err
    code, _, err = run_cli(["experiment", str(recipe), "--size", "huge", "--out", str(out)], capsys)
    assert code == 2 and "no size 'huge'" in err
    # --publish DIR: the results file, copied as <experiment>-<size>.json
    Runner(ExperimentConfig(recipe=str(recipe), size="tiny", out=str(out), progress=False,
                            publish=str(tmp_path / "pub"))).run()
    published = json.loads((tmp_path / "pub" / "mini-tiny.json").read_text())
    assert published["evaluations"]["ev"]["policies"][0]["episode_success"] == \
        res["evaluations"]["ev"]["policies"][0]["episode_success"]


def test_repository_recipes_parse_at_both_sizes():
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "experiments"
    recipes = sorted(root.glob("table-*.yaml")) + [root / "adaptive.yaml"]
    assert len(recipes) >= 5
    for path in recipes:
        for size in ("small", "full"):
            r = Runner(ExperimentConfig(recipe=str(path), size=size))
            kinds = [next(iter(s)) for s in r.steps]
            assert kinds[0] == "record" and "eval" in kinds and kinds[-1] == "report", path
            assert "${" not in json.dumps(r.steps), (path, size)


def test_every_repository_recipe_builds_at_both_sizes():
    from pathlib import Path
    for path in sorted((Path(__file__).resolve().parents[1] / "experiments").glob("*.yaml")):
        if "sizes" not in (path.read_text()):
            continue                      # a method config (distill-*.yaml), read by a step
        for size in ("small", "full"):
            log = Runner(ExperimentConfig(recipe=str(path), size=size, dry_run=True)).run()
            outs = [s["output"] for s in log["steps"]]
            assert len(outs) == len(set(outs)), (path, size)


def test_two_steps_of_one_name_are_refused(tmp_path):
    recipe = tmp_path / "dup.yaml"
    recipe.write_text("sizes: {s: {}}\nsteps:\n  - train: {name: a, data: x}\n  - eval: {name: a, checkpoints: [a]}\n")
    with pytest.raises(DpkitError, match="two steps are named 'a'"):
        Runner(ExperimentConfig(recipe=str(recipe), size="s"))


def test_rgb_table_recipe_distils_a_relative_action_rgb_teacher():
    from pathlib import Path
    recipe = Path(__file__).resolve().parents[1] / "experiments" / "table-5.4-rgb.yaml"
    log = Runner(ExperimentConfig(recipe=str(recipe), size="small", dry_run=True)).run()
    cfg = {s["name"]: s["config"] for s in log["steps"]}
    assert cfg["smooth-rgb"].env.action_mode == "ee_rel" and "rgb" in cfg["smooth-rgb"].obs
    assert tuple(cfg["teacher"].policy.obs) == ("rgb",) and cfg["teacher"].policy.action_key == "action"
    methods = {cfg[n].method for n in ("dest3-v", "dest3-pd", "consistency", "dest1", "dest2-c1", "dest2-c2")}
    assert methods == {"progressive", "consistency", "temperature", "staged"}
    assert all(cfg[n].teacher == str(cfg["teacher"].out) for n in ("dest3-v", "consistency", "dest2-c2"))
    assert list(cfg["k-teacher"].steps) == [10, 2, 1] and cfg["k-teacher"].episodes == 500


def test_action_space_recipe_trains_both_action_keys_on_one_relative_recording():
    from pathlib import Path
    recipe = Path(__file__).resolve().parents[1] / "experiments" / "action-space.yaml"
    for size in ("small", "full"):
        log = Runner(ExperimentConfig(recipe=str(recipe), size=size, dry_run=True)).run()
        cfg = {s["name"]: s["config"] for s in log["steps"]}
        assert cfg["demos"].env.action_mode == "ee_rel" and cfg["demos"].expert == "smooth"
        assert cfg["absolute"].policy.action_key == "ee_target" and cfg["relative"].policy.action_key == "action"
        assert cfg["absolute"].data == cfg["relative"].data == str(cfg["demos"].out)
        assert cfg["absolute"].seed == cfg["relative"].seed
        assert cfg["absolute"].policy.preset == cfg["relative"].policy.preset == ("tiny" if size == "small" else "chi2023")
        assert cfg["absolute"].policy.unet == cfg["relative"].policy.unet
        assert cfg["absolute"].train == cfg["relative"].train
        assert cfg["k10"].checkpoints == [str(cfg["absolute"].out), str(cfg["relative"].out)]





def test_quickstart_expert_is_scripted_and_matches_its_store(tmp_path, tiny_store):
    import shutil
    from dpkit.config import DpkitError
    from dpkit.quickstart import QuickstartConfig, quickstart
    assert QuickstartConfig().expert == "grid"
    with pytest.raises(DpkitError, match="scripted expert"):
        QuickstartConfig(expert="teleop-mouse").validate()
    out = tmp_path / "qs"
    out.mkdir()
    shutil.copytree(tiny_store, out / "demos.zarr")          # recorded by the smooth expert
    with pytest.raises(DpkitError, match="another expert"):
        quickstart(QuickstartConfig(out=str(out), expert="grid", progress=False))


@pytest.mark.slow
def test_quickstart_runs_the_whole_chain_small(tmp_path, capsys):
    out = tmp_path / "qs"
    code, text, err = run_cli(["quickstart", "--out", str(out), "--demos", "2", "--train_steps", "3",
                               "--distill_steps_per_stage", "1", "--episodes", "2", "--workers", "1",
                               "--progress", "false"], capsys)
    assert code == 0, err
    assert "report:" in text and (out / "report" / "report.html").is_file()
    assert (out / "student" / "policy" / "policy.json").is_file()
    figures = json.loads((out / "quickstart.json").read_text())
    assert [p["name"] for p in figures["policies"]] == ["teacher-k10", "student"]
    assert figures["total_s"] > 0 and set(figures["times_s"]) == {"record_s", "train_s", "distill_s", "eval_s"}
    summary = json.loads((out / "eval-student" / "summary.json").read_text())
    assert summary["policies"][0]["steps"] == 1
    # Issue 32: the report shows one video of the teacher (K=10) and one of the student.
    page = (out / "report" / "report.html").read_text()
    assert page.count("<video") == 2
    assert "<h3>teacher-k10</h3>" in page and "<h3>student</h3>" in page
    assert len(list((out / "report" / "videos").rglob("*.mp4"))) == 2


def test_table_5_5_recipe_is_time_critical_and_set_overrides_the_training_seed(tmp_path):
    from pathlib import Path
    from dpkit.results import write_results
    recipe = Path(__file__).resolve().parents[1] / "experiments" / "table-5.5.yaml"
    runner = Runner(ExperimentConfig(recipe=str(recipe), size="small", dry_run=True, set=["seed=1"]))
    cfg = {s["name"]: s["config"] for s in runner.run()["steps"]}
    demos = cfg["demos"]
    assert (demos.expert, demos.env.time_limit_s, demos.env.action_mode, demos.seed) == ("fast", 5.0, "ee_rel", 0)
    assert cfg["teacher"].seed == 1 and cfg["student"].seed == 1 and cfg["dest3"].chain[0] == 100
    ev = cfg["tc-rtx-async"]
    assert (ev.variant, ev.latency, ev.latency_profile, ev.execution) == ("time-critical", "profile", "rtx3080-seed",
                                                                          "async")
    assert cfg["tc-cpu-sync"].latency_profile.endswith("latency_profile_cpu_tiny_state.json")
    with pytest.raises(DpkitError, match="--set speed=2: expected KEY=VALUE with KEY a variable"):
        Runner(ExperimentConfig(recipe=str(recipe), size="small", set=["speed=2"]))
    with pytest.raises(DpkitError, match="--set seed: expected"):
        Runner(ExperimentConfig(recipe=str(recipe), size="small", set=["seed"]))
    write_results(tmp_path, "table-5.5", "small", {}, {}, {}, publish=str(tmp_path / "pub"),
                  stem="table-5.5-small-seed1")
    assert (tmp_path / "pub" / "table-5.5-small-seed1.json").is_file()
