"""``dpkit eval``: closed-loop evaluation of one or more policies (docs/evaluation.md).

Every policy sees the same seeded list of episodes. Episodes are cut into groups
of ``group`` (run in lockstep in one process with batched policy calls); groups go
to ``workers`` processes, each with its own copy of the policy and its envs
(:mod:`dpkit.eval.workers`). Since the groups do not depend on the number of
workers and every episode is seeded, the results do not either.

Results are written as they come (``DIR/<policy>/episodes.jsonl``, then
``DIR/summary.json``, :mod:`dpkit.eval.summary`); an interrupted evaluation resumes
where it stopped (whole groups are re-run, finished episodes are kept). A worker
that dies is replaced, the episodes it was running are marked ``crashed`` (counted
as failures) and the evaluation goes on.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from dpkit.config import DpkitError, load_recipe, save_config
from dpkit.envs.config import PushCubeConfig
from dpkit.eval.config import EvalConfig, env_config_for, make_entries
from dpkit.eval.episodes import read_episodes
from dpkit.eval.heldout import warning as heldout_warning
from dpkit.eval.summary import json_text, summarize, write_summary
from dpkit.eval.workers import run_groups
from dpkit.factory import checkpoint_fingerprint   # here since the policy server reports it too
from dpkit.outputs import output_kind, write_marker
from dpkit.seeding import episode_seed

__all__ = ["EvalConfig", "evaluate"]

# What decides the episodes (and how they are run): a resumed evaluation must match on all.
_SAME_EPISODES = {"episodes": None, "seed": None, "group": None, "vary": [], "variant": "checkpoint",
                  "env_overrides": {}, "sampler": "", "samples": 1, "execution": "sync",
                  "reanchor": True, "seam_spread": False, "rtc_finish": "none", "precision": "fp32",
                  "engine": "eager"}


def unfinished_warning(name: str, meta: dict) -> str | None:
    """One line when a checkpoint is a training's intermediate save (``step`` below the
    run's ``train_steps_total``: a training still running, or stopped), else None."""
    step, total = meta.get("step"), meta.get("train_steps_total")
    if not isinstance(step, int) or not isinstance(total, int) or step >= total:
        return None
    return (f"warning: {name} is a training checkpoint at step {step} of {total} (the training is still "
            f"running or was stopped): its figures are those of an unfinished policy")


def _moot(v: dict) -> set[str]:
    """Execution options that cannot change these episodes: sync has no seam and no rtc,
    no seam correction has nothing to spread, only rtc has a finish."""
    if v.get("execution") == "sync":
        return {"reanchor", "seam_spread", "rtc_finish"}
    return ({"seam_spread"} if not v.get("reanchor") else set()) | ({"rtc_finish"} if v.get("execution") != "rtc" else set())


def _check_resumable(saved: Path, cfg: EvalConfig) -> None:
    """A folder holding another evaluation's episodes is refused (or they would mix);
    options that do not act on them (:func:`_moot`, e.g. a new default for async's seam
    under sync) are not compared."""
    old = load_recipe(saved)
    for key, default in _SAME_EPISODES.items():
        if default is not None:
            old.setdefault(key, default)     # written before the option existed
    now = {key: getattr(cfg, key) for key in _SAME_EPISODES}
    moot = _moot(old) & _moot(now)
    for key in _SAME_EPISODES:
        if key not in moot and old.get(key) != now[key]:
            raise DpkitError(f"{saved.parent} holds an evaluation with {key}={old.get(key)} "
                             f"(now {now[key]}); use another --out")


def _prior_summaries(path: Path) -> dict[str, dict]:
    if not path.exists():
        return {}
    try:
        return {p["name"]: p for p in json.loads(path.read_text()).get("policies", [])}
    except ValueError:
        return {}


def evaluate(cfg: EvalConfig) -> dict:
    from tqdm import tqdm

    cfg.validate()
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise DpkitError(f"--out {out} is a file, not a directory: give a directory for the results")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:           # a parent is a file, no permission, ...
        raise DpkitError(f"cannot make the output directory {out}: {exc.strerror or exc}") from None
    saved = out / "eval_config.yaml"
    if saved.exists():
        _check_resumable(saved, cfg)
    found = output_kind(out)
    if found not in (None, "eval"):
        raise DpkitError(f"--out {out} holds a dpkit {found} output, not an evaluation; use another --out")
    if found is None:
        write_marker(out, "eval")
    save_config(cfg, saved)
    entries = make_entries(cfg)
    seeds = [(i, episode_seed(cfg.seed, i)) for i in range(cfg.episodes)]
    all_groups = [(g, seeds[s:s + cfg.group]) for g, s in enumerate(range(0, cfg.episodes, cfg.group))]
    summaries = []
    summary_path = out / "summary.json"
    prior = _prior_summaries(summary_path)
    for entry in entries:
        env_cfg = env_config_for(cfg, entry.meta)
        line = unfinished_warning(entry.name, entry.meta)
        if line:
            print(line, flush=True)
        pdir = out / entry.name
        pdir.mkdir(exist_ok=True)
        ep_path = pdir / "episodes.jsonl"
        fp = entry.fingerprint or checkpoint_fingerprint(entry.checkpoint, entry.meta)   # a served one: the server's
        records = {r["episode"]: r for r in read_episodes(ep_path) if r["episode"] < cfg.episodes}
        # Resume keys on the checkpoint's content: episodes of another checkpoint of the same
        # name are run again (records written before fingerprints were kept are trusted).
        stale = [i for i, r in records.items() if r.get("checkpoint_fingerprint", fp) != fp]
        if stale:
            print(f"{entry.name}: the checkpoint {entry.checkpoint} differs from the one of the {len(stale)} "
                  f"earlier episodes in {pdir}; they are run again", flush=True)
            records = {i: r for i, r in records.items() if i not in stale}
            prior.pop(entry.name, None)
        ep_path.write_text("".join(json.dumps(r) + "\n" for r in records.values()))
        todo = [(g, eps) for g, eps in all_groups if any(i not in records for i, _ in eps)]
        bar = tqdm(total=cfg.episodes, initial=len(records), desc=f"eval {entry.name}", unit="ep",
                   disable=not cfg.progress)
        log = open(ep_path, "a")

        def on_result(res, log=log, records=records, bar=bar, fp=fp):
            if res["episode"] in records:
                return
            res["checkpoint_fingerprint"] = fp
            records[res["episode"]] = res
            log.write(json.dumps(res) + "\n")
            log.flush()
            bar.update(1)
            succ = sum(r["success"] for r in records.values())
            bar.set_postfix(success=f"{succ}/{len(records)}")

        t0 = time.perf_counter()
        shared: dict = {}
        try:
            bench = run_groups(entry, env_cfg, todo, cfg, on_result, shared) if todo else {}
        finally:
            log.close()
            bar.close()
        elapsed = time.perf_counter() - t0
        if cfg.videos and cfg.videos_of == "failures":      # workers may each have filmed one too many
            from dpkit.eval.video import prune
            prune(pdir / "videos", cfg.videos)
        if not todo and entry.name in prior:
            bench = prior[entry.name].get("latency_batch1_ms") or {}
            elapsed = prior[entry.name].get("eval_seconds", elapsed)
        ordered = [records[i] for i in sorted(records)]
        summary = summarize(entry, ordered, bench, elapsed, env_cfg, cfg)
        summary["checkpoint_fingerprint"] = fp
        line = heldout_warning(entry.name, cfg.seed, summary["training_starts"])
        if line:
            print(line, flush=True)
        if shared:              # the workers' calls answered by one policy (shared_policy)
            summary["shared_policy"] = shared
        summaries.append(summary)
        (pdir / "summary.json").write_text(json_text(summary))
        write_summary(summary_path, cfg, summaries)
    if cfg.plots and isinstance(env_cfg, PushCubeConfig):     # cube trajectories: the push-cube task only
        from dpkit.eval.plots import plot_evaluation
        plot_evaluation(out, [s["name"] for s in summaries], env_cfg)
    return json.loads(summary_path.read_text())
