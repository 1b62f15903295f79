"""Render the docs' result tables from the results files they quote (issue 31).

    python scripts/render_results.py           # rewrite every rendered block in README.md and docs/*.md
    python scripts/render_results.py --check   # exit 1, one line per block, where a doc differs from its file

A rendered block in a Markdown file is

    <!-- render: NAME -->
    ...table...
    <!-- /render -->

and NAME is one of RENDERERS below: a function of the repository root that reads its results
file(s) under benchmarks/results/ and returns the block's text. So a number in such a table
is the file's number, and a table edited by hand fails ``--check`` (tests/test_render_results.py).
Tables outside blocks are not checked yet (docs/results.md says which are rendered).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

from dpkit.stats import paired_comparison, wilson_interval

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"(<!-- render: ([a-z0-9.-]+) -->\n)(.*?)(<!-- /render -->)", re.S)


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}".replace("e-0", "e-")


def _ci(pooled: dict) -> str:
    lo, hi = pooled["ci95"]
    return f"{_pct(pooled['successes'] / pooled['episodes'])} [{_pct(lo)}, {_pct(hi)}]"


def _mean_sd(row: dict) -> str:
    return f"{_pct(row['mean'])} ± {_pct(row['sd'])}" if row.get("sd") is not None else _pct(row["mean"])


def _over_seeds(rates: list[float]) -> str:
    """mean ± sd of per-training-seed rates, then each seed's."""
    sd = statistics.stdev(rates) if len(rates) > 1 else None
    return f"{_mean_sd({'mean': statistics.mean(rates), 'sd': sd})} ({', '.join(_pct(x) for x in rates)})"


def _load(root: Path, name: str) -> dict:
    path = root / "benchmarks" / "results" / name
    if not path.is_file():
        raise SystemExit(f"error: {path.relative_to(root)} is missing (a rendered table quotes it)")
    return json.loads(path.read_text())


def ablation(name: str, times: bool = False):
    """The table of a benchmarks/defaults_ablation.py results file (``times``: with each
    seed's training seconds)."""
    return lambda root: _ablation(_load(root, name), times)


def _ablation(d: dict, times: bool = False) -> str:
    lines = ["| variant | seeds | success per seed | mean ± sd | pooled [95 % CI] | "
             f"vs {d['baseline']} (McNemar p) |" + (" training per seed [s] |" if times else ""),
             "|---|---|---|---|---|---|" + ("---|" if times else "")]
    for r in d["rows"]:
        vs = r.get("vs_baseline")
        cmp = f"+{vs['a_only']} / −{vs['b_only']}, p = {_p(vs['p_value'])}" if vs else "—"
        secs = ", ".join("—" if v is None else f"{v:.0f}" for v in r.get("train_seconds", {}).values())
        lines.append(f"| {r['variant']} | {len(r['seeds'])} | {', '.join(_pct(v) for v in r['per_seed'].values())} "
                     f"| {_mean_sd(r)} | {_ci(r['pooled'])} | {cmp} |" + (f" {secs} |" if times else ""))
    return "\n".join(lines) + "\n"


def peer(results: str, latency: str, dpkit_label: str):
    """The dpkit-vs-LeRobot table of a benchmarks/peer_lerobot.py results file (and its latency file)."""
    return lambda root: _peer(root, results, latency, dpkit_label)


def _peer(root: Path, results: str, latency: str, dpkit_label: str) -> str:
    d = _load(root, results)
    lat = _load(root, latency) if (root / "benchmarks/results" / latency).is_file() else None
    returns = "mean_return" in d["dpkit"]
    lines = ["| policy | seeds | success per seed | mean ± sd | pooled [95 % CI] | "
             + ("mean return | " if returns else "") + "training, seed 0: s (samples/s) "
             "| ms per chunk K=10 / K=1 |", "|---|---|---|---|---|---|---|" + ("---|" if returns else "")]
    rows = [(dpkit_label, d["dpkit"], "dpkit_in_process_ms"),
            (f"LeRobot {d['lerobot']['version']} DiffusionPolicy (its defaults)", d["lerobot"],
             "lerobot_in_process_ms")]
    rows += [(f"LeRobot, {v['label']}", v, None) for v in d.get("variants", [])]
    for label, r, key in rows:
        t0, sps0 = r["train_seconds"].get("0"), r["samples_per_s"].get("0")
        train = f"{t0:.0f} ({sps0:.0f})" if t0 and sps0 else "—"
        ms = f"{lat[key]['10']:.1f} / {lat[key]['1']:.1f}" if lat and key else "—"
        ret = f"{r['mean_return']:.0f} | " if returns else ""
        lines.append(f"| {label} | {len(r['seeds'])} | {', '.join(_pct(v) for v in r['per_seed'].values())} | "
                     f"{_mean_sd(r)} | {_ci(r['pooled'])} | {ret}{train} | {ms} |")
    p = d["paired_dpkit_vs_lerobot"]
    lines.append("")
    lines.append(f"Paired on the {p['episodes']} shared (training seed, episode) pairs: dpkit alone succeeds in "
                 f"{p['a_only']}, LeRobot alone in {p['b_only']}, exact McNemar p = {_p(p['p_value'])}.")
    return "\n".join(lines) + "\n"


def _goal(verdict: list[tuple[str, bool, str]]) -> str:
    """The goal line under a table: each (what, met?, figure) as "what: met|missed (figure)"."""
    return "Goal: " + "; ".join(f"{what}: {'met' if ok else 'missed'} ({fig})" for what, ok, fig in verdict) + "."


def state_goal(root: Path) -> str:
    """Issue 27's state goal: each training seed on 500 episodes, its training time, the verdict."""
    d = _load(root, "state_goal.json")
    lines = ["| recipe | seeds | success per seed | mean ± sd | spread | pooled [95 % CI] | training per seed [s] |",
             "|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        times = ", ".join(f"{t:.0f}" for t in r["train_seconds"].values() if t)
        lines.append(f"| {r['variant']} | {len(r['seeds'])} | {', '.join(_pct(v) for v in r['per_seed'].values())} "
                     f"| {_mean_sd(r)} | {_pct(r['spread'])} | {_ci(r['pooled'])} | {times} |")
    r = d["rows"][0]
    low, slow = min(r["per_seed"].values()), max(t for t in r["train_seconds"].values() if t)
    verdict = [("each seed ≥ 90 %", low >= 0.9, f"lowest {_pct(low)} %"),
               ("spread ≤ 5 points", r["spread"] <= 0.05, f"{_pct(r['spread'])} points"),
               ("training ≤ 20 min", slow <= 1200, f"longest {slow / 60:.1f} min")]
    return "\n".join(lines + ["", _goal(verdict)]) + "\n"


def _pool(pols: list[dict]) -> dict:
    """Successes and episodes of several evaluations summed, with the pooled Wilson interval."""
    succ, n = sum(p["successes"] for p in pols), sum(p["episodes"] for p in pols)
    return {"successes": succ, "episodes": n, "ci95": wilson_interval(succ, n)}


def cube_size(root: Path) -> str:
    """docs/results.md's cube-size table: each policy's 3 seeds pooled per condition."""
    d = _load(root, "gen_cube_size_state.json")["conditions"]
    cols = (("eval-smaller", "4–4.5 cm"), ("eval-5cm", "5 cm (trained)"), ("eval-larger", "5.5–6 cm"))
    rows = (("absolute", "absolute EE targets"), ("relative", "relative EE deltas"),
            ("absolute-varied", "absolute, trained on 4–6 cm cubes"))
    lines = ["| policy | " + " | ".join(c for _, c in cols) + " |", "|---|" + "---|" * len(cols)]
    for key, label in rows:
        cells = []
        for cond, _ in cols:
            pooled = _pool([v for k, v in d[cond]["policies"].items() if re.fullmatch(rf"{key}-seed-\d+-k10", k)])
            lo, hi = pooled["ci95"]
            cells.append(f"{_pct(pooled['successes'] / pooled['episodes'])} % [{_pct(lo)}, {_pct(hi)}]")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def colour_shift(root: Path) -> str:
    """docs/results.md's 3-seed colour/lighting table: per cell the seeds, mean ± sd, pooled interval;
    a condition whose episodes equal the plain ones exactly (no lost or won episode) says so."""
    d = _load(root, "gen_colour_shift_3seed.json")
    cols = (("eval-plain", "plain"), ("eval-lighting", "lighting shift"), ("eval-colour", "colour shift"))
    lines = ["| policy | " + " | ".join(c for _, c in cols) + " |", "|---|" + "---|" * len(cols)]
    for key, label in (("rgb-k10", "RGB"), ("seg-k10", "segmentation")):
        cells = []
        for cond, _ in cols:
            x = d["groups"][key][cond]
            vs = x.get("vs_reference_pooled")
            ms = f"{_pct(x['success_mean'])} ± {_pct(x['success_std'])}"
            if vs and vs["lost"] == vs["won"] == 0:
                cells.append(f"the plain episodes exactly: {ms}")
                continue
            lo, hi = x["pooled_ci95"]
            cells.append(f"{' / '.join(_pct(p['success_rate']) for p in x['per_seed'])}: {ms} [{_pct(lo)}, {_pct(hi)}]")
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# The seed's figures beside dpkit's (thesis Tables 5.4 and 5.5; RTX 3080, 1000 episodes): constants
# of the comparison, not results of this repository.
SEED_T54 = {("teacher", 10): "74.5 %", ("original", 2): "10.1 %", ("original", 1): "0.6 % (Table 5.5)",
            ("progressive", 2): "70.2 % (Dest3)", ("progressive", 1): "26.5 % (Table 5.5)"}


def distill_rgb(root: Path) -> str:
    """docs/results.md's Table 5.4 for the tiny RGB teacher: the rows named below, each with its
    share of the teacher and, for the students, the goal it is held to."""
    d = _load(root, "distill_rgb30k.json")
    rows = {r["name"]: r for r in d["rows"]}
    show = (("rgb30k-teacher-K10", "teacher", "teacher"), ("rgb30k-teacher-K2", "original (undistilled)", "original"),
            ("rgb30k-teacher-K1", "original (undistilled)", "original"),
            ("rgb30k-v-K2", "progressive, v-student (1000 it./stage)", "progressive"),
            ("rgb30k-v-K1", "progressive, v-student (1000 it./stage)", "progressive"))
    lines = ["| policy | K | dpkit (small, CPU) | of the teacher | seed (Table 5.4, 1000 ep.) |",
             "|---|---|---|---|---|"]
    for name, label, kind in show:
        r = rows[name]
        share = "–" if name == d["reference"].rsplit("/", 1)[-1] else f"{_pct(r['of_reference'])} %"
        goal = d["goals"].get(str(r["steps"])) if r.get("distilled") else None
        if goal is not None:
            share += f" (goal {100 * goal:.0f} %: {'met' if r['of_reference'] >= goal else 'missed'})"
        lo, hi = r["ci95"]
        lines.append(f"| {label} | {r['steps']} | {_pct(r['success_rate'])} % [{_pct(lo)}, {_pct(hi)}] | {share} | "
                     f"{SEED_T54[(kind, r['steps'])]} |")
    return "\n".join(lines) + "\n"


def failures(name: str):
    """The table of a benchmarks/failures.py results file: each failure mode pooled, with
    its share of the failures and the per-evaluation counts."""
    return lambda root: _failures(_load(root, name))


def _failures(d: dict) -> str:
    pooled, per = d["pooled"], d["per_policy"]
    lines = ["| failure mode | episodes | share of failures | per evaluation | mean final distance [cm] |",
             "|---|---|---|---|---|"]
    for mode, n in pooled["counts"].items():
        if not n:
            continue
        each = " / ".join(str(p["counts"][mode]) for p in per.values())
        dist = pooled["by_mode"][mode]["final_dist_m"]
        lines.append(f"| {mode} | {n} | {_pct(n / pooled['failures'])} % | {each} | "
                     f"{'—' if dist is None else f'{100 * dist:.1f}'} |")
    lines.append(f"| all failures | {pooled['failures']} of {pooled['episodes']} episodes | | "
                 f"{' / '.join(str(p['failures']) for p in per.values())} | |")
    return "\n".join(lines) + "\n"


def _paired(a: dict, b: dict) -> float:
    """Exact McNemar p of two policies of one results file on the same episodes."""
    x, y = ({i: c == "1" for i, c in enumerate(r["episode_success"])} for r in (a, b))
    return paired_comparison(x, y)["p_value"]


def _cell(r: dict | None, ref: dict | None = None) -> str:
    if r is None:
        return "—"
    lo, hi = r["ci95"]
    out = f"{_pct(r['success_rate'])} [{_pct(lo)}, {_pct(hi)}]"
    return out + (f" (p {_p(_paired(ref, r))})" if ref is not None else "")


# Table 5.5's execution modes and the recipe steps that ran them (rtx3080-seed): async and rtc
# are dpkit's defaults since stop 41 (the seam correction spread past the step limit); "-one"
# the correction on one action (the default up to stop 40), "-plain" none (up to stop 38).
_T55_STEPS = {"sync": ("sync",), "async": ("async-spread", "async-spread-more", "async-spread-rest"),
              "rtc": ("rtc-spread", "rtc-spread-rest"), "async-one": ("async",), "rtc-one": ("rtc",),
              "async-plain": ("async-plain",), "rtc-plain": ("rtc-plain",)}


def _t55_mode(ev: dict, mode: str, prof: str = "rtx") -> dict:
    """One seed's results of ``mode`` by policy, merged over the steps that ran it (this
    machine's profile, ``cpu``, ran each mode in one step: ``tc-cpu-async-spread`` ...)."""
    out: dict = {}
    for step in (_T55_STEPS[mode] if prof == "rtx" else (_T55_STEPS[mode][0],)):
        out |= ev.get(f"tc-{prof}-{step}", {})
    return out


def _t55_kept(evs: dict) -> list[str]:
    """What distillation kept of each seed's teacher: the students without latency against
    the teacher at K = 10 without latency on the same episodes, and what distilling cost."""
    have = {s: e["tc-free-students"] | e.get("tc-free-fast", {}) | e.get("tc-free-faster", {})
            for s, e in evs.items() if "tc-free-students" in e and "tc-free" in e}
    if not have:
        return []
    seeds = list(have)
    out = [f"**What distillation kept** (no latency, 500 episodes, training seeds {', '.join(map(str, seeds))}; "
           "kept: the student's success over its own seed's teacher at K = 10 on the same episodes; cost: "
           "distillation seconds over the teacher's training seconds, on this 2-core CPU):", "",
           "| student | " + " | ".join(f"seed {s}: success (kept)" for s in seeds) + " | kept, mean | cost (each seed) |",
           "|---|" + "---|" * (len(seeds) + 2)]
    for nm in dict.fromkeys(n for e in have.values() for n in e):
        cells, kept, cost = [], [], []
        for s in seeds:
            r, t = have[s].get(nm), evs[s]["tc-free"]["teacher-K10-no-latency"]
            if r is None:
                cells.append("—")
                continue
            kept.append(r["success_rate"] / t["success_rate"])
            cells.append(f"{_pct(r['success_rate'])} ({100 * kept[-1]:.0f} %)")
            if r.get("distill_seconds") and r.get("train_seconds"):
                cost.append(f"{100 * r['distill_seconds'] / r['train_seconds']:.0f} %")
        out.append(f"| {nm.removesuffix('-no-latency')} | " + " | ".join(cells) +
                   f" | {100 * statistics.mean(kept):.0f} % | {', '.join(cost) or '—'} |")
    return out + [""]


def table_5_5(root: Path) -> str:
    """Issue 29's Table 5.5: every policy under each latency profile and execution mode for
    training seed 0 (p = exact McNemar against sync on the same episodes), the seam correction's
    variants and every policy over every training seed published (``--set seed=N``:
    table-5.5-small-seedN.json), then the goals, on the mean over training seeds."""
    d = _load(root, "table-5.5-small.json")
    files = {0: d} | {int(f.stem.rsplit("seed", 1)[1]): json.loads(f.read_text())
                      for f in sorted((root / "benchmarks" / "results").glob("table-5.5-small-seed*.json"))}
    evs = {s: _steps(f) for s, f in files.items()}
    ev = evs[0]
    free = ev.get("tc-free", {}).get("teacher-K10-no-latency")
    lines = []
    for prof, label in (("rtx", "`rtx3080-seed` profile"), ("cpu", "this machine's profile (2-core CPU)")):
        sync = _t55_mode(ev, "sync", prof)
        if not sync:
            continue
        spread = bool(_t55_mode(ev, "async", prof))
        asy, rtc = (_t55_mode(ev, m if spread else f"{m}-one", prof) for m in ("async", "rtc"))
        how = ("async and rtc as dpkit runs them by default, the seam correction spread past the step limit"
               if spread else "async and rtc with the seam correction on one action, as up to stop 40")
        n = d["evaluations"][f"tc-{prof}-sync"]["episodes"]
        lines += [f"**{label}**, {n} episodes (training seed 0; {how}):", "",
                  "| policy | charged per call [ms] | sync | async (p vs sync) | rtc (p vs sync) |",
                  "|---|---|---|---|---|"]
        for name, r in sync.items():
            sim = (r.get("sim_latency_ms") or {}).get("mean")
            rtc_cell = _cell(rtc[name], r) if name in rtc else \
                "= async (not guidable)" if r["kind"] == "adaptive" else "= async (1 step)"
            lines.append(f"| {name} | {'—' if sim is None else f'{sim:.0f}'} | {_cell(r)} | "
                         f"{_cell(asy.get(name), r)} | {rtc_cell} |")
        lines.append("")
    if free:
        more = ev.get("tc-free-k", {})
        lines += [f"Reference: the teacher at K = 10 when thinking is free (no latency): {_cell(free)}"
                  + "".join(f"; K = {nm.split('-')[1][1:]}: {_cell(r, free)}" for nm, r in more.items())
                  + (" (p vs K = 10)" if more else "") + ".", ""]
        frees = [{**e.get("tc-free", {}), **e.get("tc-free-k", {})} for e in evs.values()]
        if len(frees) > 1 and any(f.keys() - {"teacher-K10-no-latency"} for f in frees):
            names = dict.fromkeys(nm for f in frees for nm in f)
            lines += ["No latency, over training seeds: " + "; ".join(
                f"K = {nm.split('-')[1][1:]} {_over_seeds([f[nm]['success_rate'] for f in frees if nm in f])}"
                for nm in names) + ".", ""]

    lines += _t55_kept(evs)

    by_seed = [{m: _t55_mode(e, m) for m in _T55_STEPS} for e in evs.values()]   # each seed's modes, merged once

    def rates(mode: str, name: str) -> list[float]:
        return [b[mode][name]["success_rate"] for b in by_seed if name in b[mode]]

    def mean(mode: str, name: str) -> float:
        r = rates(mode, name)
        return statistics.mean(r) if r else float("nan")

    def cell(mode: str, name: str) -> str:
        r = rates(mode, name)
        return _over_seeds(r) if r else "—"

    def pairs(mode: str, base: str, name: str) -> list[tuple[float, float]]:
        """(mode, base) success of each training seed that ran both."""
        return [(b[mode][name]["success_rate"], b[base][name]["success_rate"])
                for b in by_seed if name in b[mode] and name in b[base]]

    def diffs(mode: str, name: str) -> list[float]:
        """(mode - sync) of each training seed that ran both."""
        return [x - y for x, y in pairs(mode, "sync", name)]

    def gain(mode: str, name: str) -> str:
        both = diffs(mode, name)
        return f"{100 * statistics.mean(both):+.1f} ({len(both)})" if both else "—"

    def paired(mode: str, name: str) -> float:
        both = diffs(mode, name)
        return statistics.mean(both) if both else float("nan")

    variants = [(v, base, label) for v, base, label in (
        ("async", "async-one", "async: spread past the step limit (default) vs on one action"),
        ("rtc", "rtc-one", "rtc: spread past the step limit (default) vs on one action"),
        ("async-plain", "async-one", "async: no correction (up to stop 38) vs on one action"),
        ("rtc-plain", "rtc-one", "rtc as up to stop 38 (no correction, committed positions set) vs on one action"))
        if any(b[v] for b in by_seed)]
    if variants:
        lines += ["**The seam correction** (`rtx3080-seed`, 500 episodes each; each variant against the "
                  "correction on one action, on the same episodes; mean over the training seeds that ran both "
                  "(each seed's difference, in points)):", "",
                  "| variant | policy | success | on one action | difference (each seed) |", "|---|---|---|---|---|"]
        for v, base, label in variants:
            names = dict.fromkeys(nm for b in by_seed for nm in b[v])
            for nm in names:
                both = pairs(v, base, nm)
                if not both:
                    continue
                d = [x - y for x, y in both]
                lines.append(f"| {label} | {nm} | {_pct(statistics.mean(x for x, _ in both))} | "
                             f"{_pct(statistics.mean(y for _, y in both))} | "
                             f"{100 * statistics.mean(d):+.1f} ({', '.join(f'{100 * x:+.1f}' for x in d)}) |")
        lines.append("")
    rs = ev.get("tc-rtx-sync", {})
    if len(files) > 1 and rs:
        seeds = ", ".join(str(s) for s in files)
        lines += [f"**Over training seeds** ({seeds}; `rtx3080-seed`, 500 episodes each; async and rtc as dpkit "
                  "runs them by default; mean ± sd (each seed), gain: mean over seeds of the paired difference, "
                  "in points (seeds)):", "",
                  "| policy | sync | async | rtc | async − sync | rtc − sync |", "|---|---|---|---|---|---|"]
        for name in rs:
            same = name not in by_seed[0]["rtc-one"]     # 1 step or not guidable: rtc is async
            lines.append(f"| {name} | {cell('sync', name)} | {cell('async', name)} | "
                         f"{'= async' if same else cell('rtc', name)} | {gain('async', name)} | "
                         f"{'= async' if same else gain('rtc', name)} |")
        lines.append("")
    if rs:
        def best(names):
            return max((max(mean("sync", nm), mean("async", nm)), nm) for nm in names if nm in rs)
        one, one_name = best(["dest3-1-step", "student-1-step", "consistency-1"])
        two, two_name = best(["dest3-2-steps", "student-2-steps"])
        t_sync = mean("sync", "teacher-K10")
        t_gain = max(paired("async", "teacher-K10"), paired("rtc", "teacher-K10"))
        s_gain = paired("async", "student-1-step")
        fixed, fixed_name = best([nm for nm in rs if nm.startswith("teacher-K")])
        adapt, adapt_name = best([nm for nm in rs if nm.startswith("adaptive")])
        goals = [("best 1-step student ≥ 53 %", one >= 0.53, f"{one_name} {_pct(one)} %"),
                 ("best 2-step student ≥ 57.7 %", two >= 0.577, f"{two_name} {_pct(two)} %"),
                 ("the K = 10 teacher drops once its latency is charged", free is not None and
                  t_sync < free["success_rate"], f"{_pct(free['success_rate']) if free else '—'} → {_pct(t_sync)} %"),
                 ("async/rtc beat sync by ≥ 5 points for the K = 10 teacher", t_gain >= 0.05,
                  f"{100 * t_gain:+.1f} points"),
                 ("async loses ≤ 1 point for the 1-step student", s_gain >= -0.01, f"{100 * s_gain:+.1f} points"),
                 ("adaptive beats the best fixed K by ≥ 3 points", adapt - fixed >= 0.03,
                  f"{adapt_name} {_pct(adapt)} vs {fixed_name} {_pct(fixed)} %")]
        lines.append(f"Goals (`rtx3080-seed`, async and rtc by default; mean over the training seeds that ran each "
                     "mode; a gain: over the seeds that ran both modes; best of sync and async where a policy has both): "
                     + "; ".join(f"{w}: **{'met' if ok else 'missed'}** ({fig})" for w, ok, fig in goals) + ".")
    return "\n".join(lines) + "\n"


def _by_seed(root: Path, stem: str, required: bool = False) -> list[dict]:
    """Every published training seed of a recipe (``stem``.json, ``stem``-seedN.json), by seed;
    ``required``: none is an error (a rendered table quotes them)."""
    files = sorted((root / "benchmarks" / "results").glob(f"{stem}*.json"))
    docs = [json.loads(f.read_text()) for f in files if f.stem == stem or f.stem.startswith(f"{stem}-seed")]
    if required and not docs:
        raise SystemExit(f"error: benchmarks/results/{stem}.json is missing (a rendered table quotes it)")
    return sorted(docs, key=lambda d: d["vars"]["seed"])


def _flat(doc: dict) -> dict:
    """A results file's policies by name, over all its evaluations (names unique across them)."""
    return {p["name"]: p for ev in doc["evaluations"].values() for p in ev["policies"]}


def _steps(doc: dict) -> dict:
    """A results file's policies by evaluation step, then by name (Table 5.5 names a policy in every step)."""
    return {name: {p["name"]: p for p in ev["policies"]} for name, ev in doc["evaluations"].items()}


def _pooled_pair(pairs: list[tuple[dict, dict]]) -> dict:
    """McNemar over every (training seed, episode) pair of two policies evaluated side by side."""
    a = {(s, i): c == "1" for s, (x, _) in enumerate(pairs) for i, c in enumerate(x["episode_success"])}
    b = {(s, i): c == "1" for s, (_, y) in enumerate(pairs) for i, c in enumerate(y["episode_success"])}
    return paired_comparison(a, b)


def table_5_1(root: Path) -> str:
    """docs/results.md's Table 5.1 on the current defaults (experiments/table-5.1-defaults.yaml):
    each training seed's file, RGB vs segmentation at K = 10 on the same episodes."""
    docs = _by_seed(root, "table-5.1-defaults-small", required=True)
    seeds = [d["vars"]["seed"] for d in docs]
    names = ("RGB-K10", "segmentation-K10")
    pols = {n: [_flat(d)[n] for d in docs] for n in names}
    n_ep = pols[names[0]][0]["episodes"]
    lines = ["| | RGB | segmentation | seed: RGB / segmentation |", "|---|---|---|---|"]
    lines.append(f"| success at K = 10, mean ± sd of {len(seeds)} training seed{'s' if len(seeds) > 1 else ''} "
                 f"({', '.join(map(str, seeds))}) | " + " | ".join(_over_seeds([p["success_rate"] for p in pols[n]])
                                                          for n in names) + " | 71.0 / 72.3 |")
    lines.append(f"| pooled ({len(seeds)} × {n_ep} ep.) | " + " | ".join(_ci(_pool(pols[n])) for n in names) + " | – |")
    lines.append("| paired p (McNemar, per seed) | " + ", ".join(_p(_paired(a, b)) for a, b in
                                                          zip(*(pols[n] for n in names))) + " | | – |")
    if len(seeds) > 1:
        pair = _pooled_pair(list(zip(*(pols[n] for n in names))))
        lines.append(f"| episodes won alone, all seeds paired (McNemar p = {_p(pair['p_value'])}) | {pair['a_only']} | "
                     f"{pair['b_only']} | – |")
    lines.append("| training time per seed (s) | " + " | ".join(", ".join(f"{p['train_seconds']:.0f}" for p in pols[n])
                                                         for n in names) + " | – |")
    return "\n".join(lines) + "\n"


def rgb_goal(root: Path) -> str:
    """Issue 27's RGB goal (docs/policy.md): Table 5.1's RGB policy on the current defaults,
    each training seed on its 500 episodes, its training time and failures, the verdict."""
    docs = _by_seed(root, "table-5.1-defaults-small", required=True)
    pols = [_flat(d)["RGB-K10"] for d in docs]
    modes = ("still pushing", "near miss", "overshot")
    lines = ["| training seed | success at K = 10 [95 % CI] | training [min] | failures | "
             + " / ".join(modes) + " / other |", "|---|---|---|---|---|"]
    for d, p in zip(docs, pols):
        counts = p["failure_modes"]["counts"]
        other = p["failure_modes"]["failures"] - sum(counts[m] for m in modes)
        lines.append(f"| {d['vars']['seed']} | {_ci(p)} | {p['train_seconds'] / 60:.1f} | "
                     f"{p['failure_modes']['failures']} | {' / '.join(str(counts[m]) for m in modes)} / {other} |")
    if len(pols) > 1:
        lines.append(f"| mean ± sd; pooled | {_over_seeds([p['success_rate'] for p in pols])}; {_ci(_pool(pols))} "
                     "| | | |")
    low, slow = min(p["success_rate"] for p in pols), max(p["train_seconds"] for p in pols)
    verdict = [("≥ 85 % on each of at least 2 training seeds", low >= 0.85 and len(pols) >= 2,
                f"{len(pols)} seed{'s' if len(pols) > 1 else ''}, lowest {_pct(low)} %"),
               ("training ≤ 60 min", slow <= 3600, f"longest {slow / 60:.1f} min")]
    return "\n".join(lines + ["", _goal(verdict)]) + "\n"


def table_5_2(root: Path) -> str:
    """docs/results.md's Table 5.2 on the current defaults: each training seed's file
    (table-5.2-small.json, -seedN.json), smooth vs grid with the scores beside."""
    docs = _by_seed(root, "table-5.2-small", required=True)
    scores = docs[0]["scores"]["scores"]
    seeds = [d["vars"]["seed"] for d in docs]
    pols = {n: [_flat(d)[n] for d in docs] for n in ("smooth", "grid")}
    n_ep = pols["smooth"][0]["episodes"]
    lines = ["| | good (`smooth`) | bad (`grid`) | seed: good / bad |", "|---|---|---|---|"]
    lines.append(f"| success at K = 10, mean ± sd of {len(seeds)} training seed{'s' if len(seeds) > 1 else ''} "
                 f"({', '.join(map(str, seeds))}) | " + " | ".join(_over_seeds([p["success_rate"] for p in pols[n]])
                                                          for n in ("smooth", "grid")) + " | 74.5 / 71.0 |")
    pooled = {n: _pool(pols[n]) for n in ("smooth", "grid")}
    lines.append(f"| pooled ({len(seeds)} × {n_ep} ep.) | {_ci(pooled['smooth'])} | {_ci(pooled['grid'])} | – |")
    lines.append("| paired p (McNemar, per seed) | " + ", ".join(_p(_paired(a, b)) for a, b in
                                                          zip(pols["smooth"], pols["grid"])) + " | | – |")
    if len(seeds) > 1:
        pair = _pooled_pair(list(zip(pols["smooth"], pols["grid"])))
        lines.append(f"| episodes won alone, all seeds paired (McNemar p = {_p(pair['p_value'])}) | {pair['a_only']} | "
                     f"{pair['b_only']} | – |")
    seed_scores = {"smoothness": "63.2 / 53.8", "error_handling": "78.4 / 72.8"}
    for key in ("smoothness", "coverage", "diversity", "error_handling"):
        lines.append(f"| {key.replace('_', ' ')} | {scores['smooth'][key]:.1f} | {scores['grid'][key]:.1f} | "
                     f"{seed_scores.get(key, '–')} |")
    return "\n".join(lines) + "\n"


# Table 5.4 on the current defaults (experiments/table-5.4-defaults.yaml): each row's policy name
# in the results file, its label, K, and the seed's figure (Table 5.4, 1000 episodes; the 1-step
# rows from its Table 5.5, there on the time-critical task).
_T54_ROWS = [("teacher-K10", "teacher", 10, "74.5"),
             ("original-K2", "original (undistilled)", 2, "10.1"),
             ("dest1-K2", "Dest1 (temperature, not scaled)", 2, "13.6"),
             ("dest2-c1-K2", "Dest2 config 1", 2, "35.8"),
             ("dest2-c2-K2", "Dest2 config 2", 2, "50.2"),
             ("dest3-K2", "Dest3 (the seed's progressive; its 3-step stage)", 2, "70.2"),
             ("temperature-K2", "temperature, scaled, s from 0 (dpkit)", 2, "–"),
             ("temperature-seed-K2", "temperature, scaled, s from 1 (the seed's Alg. 2)", 2, "–"),
             ("consistency-K2", "consistency", 2, "–"),
             ("student-K2", "*dpkit:* progressive student (default, 0.02 × epochs)", 2, "–"),
             ("original-K1", "original (undistilled)", 1, "0.6 (Table 5.5)"),
             ("dest3-K1", "Dest3 (the seed's progressive)", 1, "26.5 (Table 5.5)"),
             ("consistency-K1", "consistency", 1, "–"),
             ("student-K1", "*dpkit:* progressive student (default, 0.02 × epochs)", 1, "–")]
_T54_GOALS = (("student-K2", 0.97), ("student-K1", 0.95))


def _distill_cost(root: Path) -> dict[int, float]:
    """distill_cost.json (optional): training seed -> the student's re-timed cost fraction."""
    if not (root / "benchmarks" / "results" / "distill_cost.json").is_file():
        return {}
    out = {}
    for r in _load(root, "distill_cost.json")["rows"]:
        m = re.search(r"-seed(\d+)/?$", r["run"])
        out[int(m.group(1)) if m else 0] = r["cost_fraction"]
    return out


def table_5_4(root: Path) -> str:
    """docs/results.md's Table 5.4 on the current defaults: every training seed's file
    (table-5.4-defaults-small.json, -seedN.json); each student over its own seed's teacher at
    K = 10 on the same episodes, what distilling cost against the teacher's training, and the
    issue's distillation goals per seed."""
    docs = _by_seed(root, "table-5.4-defaults-small", required=True)
    seeds = [d["vars"]["seed"] for d in docs]
    by_seed = [_flat(d) for d in docs]
    teachers = [b["teacher-K10"] for b in by_seed]
    n_ep = teachers[0]["episodes"]
    lines = ["| policy | K | " + " | ".join(f"seed {s}: success (kept)" for s in seeds) +
             f" | mean ± sd | kept, mean | pooled ({len(seeds)} × {n_ep} ep.) | vs undistilled at its K: won / lost, p "
             "| cost (each seed) | seed (1000 ep.) |",
             "|---|---|" + "---|" * (len(seeds) + 6)]
    for name, label, k, theirs in _T54_ROWS:
        rows = [b.get(name) for b in by_seed]
        if all(r is None for r in rows):
            continue
        have = [(r, t) for r, t in zip(rows, teachers) if r is not None]
        kept = [r["success_rate"] / t["success_rate"] for r, t in have]
        cells = ["—" if r is None else _pct(r["success_rate"]) +
                 ("" if name == "teacher-K10" else f" ({100 * r['success_rate'] / t['success_rate']:.0f} %)")
                 for r, t in zip(rows, teachers)]
        cost = [f"{100 * r['distill_seconds'] / r['train_seconds']:.1f} %" for r, _ in have
                if r.get("distill_seconds") and r.get("train_seconds")]
        sd = statistics.stdev([r["success_rate"] for r, _ in have]) if len(have) > 1 else None
        base = f"original-K{k}"
        both = [(b[name], b[base]) for b in by_seed if name in b and base in b]
        vs = "–"
        if name not in ("teacher-K10", base) and both:
            pair = _pooled_pair(both)
            vs = f"{pair['a_only']} / {pair['b_only']}, p = {_p(pair['p_value'])}"
        lines.append(f"| {label} | {k} | " + " | ".join(cells) +
                     f" | {_mean_sd({'mean': statistics.mean(r['success_rate'] for r, _ in have), 'sd': sd})} | "
                     f"{'–' if name == 'teacher-K10' else f'{100 * statistics.mean(kept):.0f} %'} | "
                     f"{_ci(_pool([r for r, _ in have]))} | {vs} | {', '.join(cost) or '–'} | {theirs} |")
    goals = []
    for name, share in _T54_GOALS:
        kept = [b[name]["success_rate"] / t["success_rate"] for b, t in zip(by_seed, teachers) if name in b]
        if kept:
            goals.append(f"{name.replace('-K', ' at K = ')} ≥ {100 * share:.0f} % of its teacher on every seed: "
                         f"**{'met' if min(kept) >= share else 'missed'}** "
                         f"({', '.join(f'{100 * x:.1f} %' for x in kept)})")
    costs = [b["student-K1"]["distill_seconds"] / b["student-K1"]["train_seconds"] for b in by_seed
             if b.get("student-K1", {}).get("distill_seconds") and b["student-K1"].get("train_seconds")]
    if costs:
        goals.append(f"the student's distillation ≤ 10 % of its teacher's training time: "
                     f"**{'met' if max(costs) <= 0.10 else 'missed'}** ({', '.join(f'{100 * c:.1f} %' for c in costs)})")
    retimed = _distill_cost(root)
    if retimed:
        goals.append("the same, both re-timed in one run (`benchmarks/distill_cost.py`, the teacher's time estimated "
                     f"from two shorter trainings of its own config): **{'met' if max(retimed.values()) <= 0.10 else 'missed'}** ("
                     + ", ".join(f"seed {s}: {100 * c:.1f} %" for s, c in sorted(retimed.items())) + ")")
    return "\n".join(lines) + "\n\n" + f"Goals ({len(seeds)} training seed{'s' if len(seeds) > 1 else ''}): " + \
        "; ".join(goals) + ".\n"


_QS_LABELS = {"smooth": "`smooth` expert", "grid": "`grid` expert", "smooth-few": "`smooth`, first 30",
              "grid-few": "`grid`, first 30", "smooth-best": "`smooth`, 30 % least smooth dropped",
              "grid-best": "`grid`, 30 % least smooth dropped", "smooth-hole": "`smooth`, starts at y ≥ 0.10 dropped",
              "smooth-shaky2": "`smooth`, jitter 2 mm", "smooth-shaky5": "`smooth`, jitter 5 mm",
              "grid-shaky3": "`grid`, jitter 3 mm"}


def _quality_study(root: Path, name: str = "quality_vs_success.json") -> dict:
    """quality_vs_success.json (or another study file), checked against the results files it was computed from."""
    from dpkit.data.quality.study import load, study
    d = _load(root, name)
    again = study(load([root / p for p in d["inputs"]], first_episode=d["method"].get("first_episode", 0)),
                  draws=d["method"]["draws"], seed=d["method"]["seed"])
    if json.loads(json.dumps(again)) != {k: d[k] for k in again}:
        raise SystemExit(f"error: benchmarks/results/{name} differs from its inputs (re-run: {d['command']})")
    return d


def quality_stores(root: Path) -> str:
    """docs/data-quality.md: each store's scores and the success of the policy trained on it."""
    d = _quality_study(root)
    n_seeds = len(d["training_seeds"])
    lines = ["| store | demos | smoothness | coverage | diversity | error handling | success %, mean ± sd (per seed) "
             f"| pooled % ({n_seeds} × {d['stores'][0]['pooled']['episodes'] // n_seeds} ep.) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in sorted(d["stores"], key=lambda r: -r["success_mean"]):
        lines.append(f"| {_QS_LABELS.get(r['store'], r['store'])} | {r['demos']} | {r['smoothness']:.1f} | "
                     f"{r['coverage']:.1f} | {r['diversity']:.1f} | {r['error_handling']:.1f} | "
                     f"{_over_seeds(r['success_by_seed'])} | {_ci(r['pooled'])} |")
    return "\n".join(lines) + "\n"


def quality_correlations(root: Path, name: str = "quality_vs_success.json") -> str:
    """docs/data-quality.md: Spearman's rho of each score with success, interval and p."""
    d = _quality_study(root, name)
    lines = ["| predictor | ρ (Spearman) | 95 % interval (bootstrap) | permutation p |", "|---|---|---|---|"]
    for key, c in d["correlations"].items():
        label = "number of demonstrations" if key == "episodes" else key.replace("_", " ")
        if c["rho"] is None:
            lines.append(f"| {label} | undefined (one value) | – | – |")
            continue
        lines.append(f"| {label} | {c['rho']:+.2f} | [{c['ci95'][0]:+.2f}, {c['ci95'][1]:+.2f}] | "
                     f"{_p(c['p_permutation'])} |")
    return "\n".join(lines) + "\n"


def heldout(root: Path) -> str:
    """docs/evaluation.md: what evaluating on the recordings' seed did to the published tables
    (benchmarks/heldout.py), each row's published rate checked against its results file."""
    d = _load(root, "heldout_reanalysis.json")
    files = {f: _load(root, f) for f in {r["file"] for r in d["rows"]}}       # each file once, not per row
    for r in d["rows"]:
        pol = next(p for p in files[r["file"]]["evaluations"][r["evaluation"]]["policies"]
                   if p["name"] == r["policy"])
        if pol["successes"] != r["all"]["successes"] or pol["episodes"] != r["all"]["episodes"]:
            raise SystemExit(f"error: heldout_reanalysis.json differs from {r['file']} ({r['policy']}); "
                             f"re-run: {d['command']}")
    lines = ["| results files | rows | episodes on training starts / held out, per evaluation | "
             "training starts − held out, mean (rows +/−) | published − held out, mean [min, max] |",
             "|---|---|---|---|---|"]
    for e in d["by_experiment"]:
        on, held = e["on_training_starts_per_row"], e["heldout_per_row"]
        span = (lambda xs: f"{xs[0]}" if len(xs) == 1 else f"{xs[0]}–{xs[-1]}")
        lines.append(f"| {e['experiment']} ({e['files']} seeds) | {e['rows']} | {span(on)} / {span(held)} | "
                     f"{e['on_minus_heldout_mean']:+.1f} points ({e['rows_better_on_training_starts']} / "
                     f"{e['rows_better_heldout']}) | {e['published_minus_heldout_mean']:+.1f} "
                     f"[{e['published_minus_heldout_min']:+.1f}, {e['published_minus_heldout_max']:+.1f}] |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# docs/results.md's opening table: each of the seed's claims, the seed's figure, ours from the
# results files, and a verdict by a rule fixed here (not by hand):
#   A beats B      agrees when A's mean is higher and the pooled paired McNemar p < 0.05 (every
#                  training seed's shared episodes); "the other way round" when B wins so; else level
#   A ≈ B          agrees when that p ≥ 0.05
#   fails          agrees when the policy keeps < 50 % of its own K = 10 teacher (the seed's
#                  undistilled teacher kept 14 % at 2 steps, 1 % at 1 step)
#   keeps          agrees when the student keeps ≥ 90 % of its teacher (the seed's Dest3: 94 %)
#   predicts       agrees when the score's rank correlation with success is positive and its
#                  interval excludes 0

def _mean(pols: list[dict]) -> float:
    return statistics.mean(p["success_rate"] for p in pols)


def _ms(pols: list[dict]) -> str:
    rates = [p["success_rate"] for p in pols]
    return f"{_pct(statistics.mean(rates))}" + (f" ± {_pct(statistics.stdev(rates))}" if len(rates) > 1 else "") + " %"


def _beats(a: list[dict], b: list[dict]) -> tuple[str, str]:
    """(figure, verdict) of the claim "a beats b", each list one policy per training seed."""
    pair = _pooled_pair(list(zip(a, b)))
    fig = f"{_ms(a)} vs {_ms(b)} (paired p = {_p(pair['p_value'])})"
    if pair["p_value"] < 0.05:
        return fig, "yes" if _mean(a) > _mean(b) else "**no**: the other way round"
    return fig, "**no**: level within the noise" + (" (same direction)" if _mean(a) > _mean(b) else "")


def _kept(pols: list[dict], teachers: list[dict]) -> float:
    return statistics.mean(p["success_rate"] / t["success_rate"] for p, t in zip(pols, teachers))


def _claims_5_1(root: Path) -> list[tuple]:
    docs = _by_seed(root, "table-5.1-defaults-small")
    rows = []
    if docs:                                    # Table 5.1 on the current defaults, once published
        seg, rgb = ([_flat(d)[n] for d in docs] for n in ("segmentation-K10", "RGB-K10"))
        pair = _pooled_pair(list(zip(seg, rgb)))
        rows.append(("segmentation ≈ RGB in distribution (Table 5.1)", "72.3 vs 71.0 %",
                     f"{_ms(seg)} vs {_ms(rgb)} (paired p = {_p(pair['p_value'])}), {seg[0]['episodes']} episodes per seed",
                     len(docs), "current defaults",
                     "yes: level within the noise" if pair["p_value"] >= 0.05 else "**no**: they differ"))
    d = _load(root, "gen_colour_shift_3seed.json")
    g = d["groups"]
    n = len(g["seg-k10"]["seeds"])
    recipe = "ε, relative actions, 5000 steps"

    def ms(key, cond):
        x = g[key][cond]
        return f"{_pct(x['success_mean'])} ± {_pct(x['success_std'])} %"
    p = d["between_groups"]["eval-plain: seg-k10 - rgb-k10"]["p_value"]
    lost = {k: g[k]["eval-lighting"]["vs_reference_pooled"]["p_value"] for k in ("rgb-k10", "seg-k10")}
    seg_keeps = lost["seg-k10"] >= 0.05 and lost["rgb-k10"] < 0.05
    plain = ("segmentation ≈ RGB in distribution (Table 5.1)", "72.3 vs 71.0 %",
             f"{ms('seg-k10', 'eval-plain')} vs {ms('rgb-k10', 'eval-plain')} (paired p = {_p(p)})", n, recipe,
             "yes: level within the noise" if p >= 0.05 else "**no**: they differ")
    # the 3-seed colour-shift row stands beside the current defaults' until those have 3 seeds too
    return rows + ([plain] if len(docs) < 3 else []) + [
            ("segmentation keeps its success under a lighting change (§5.2)", "–",
             f"RGB {ms('rgb-k10', 'eval-plain')} → {ms('rgb-k10', 'eval-lighting')} (p = {_p(lost['rgb-k10'])}), "
             f"segmentation {ms('seg-k10', 'eval-plain')} → {ms('seg-k10', 'eval-lighting')}"
             + (" (the same episodes exactly)" if not g["seg-k10"]["eval-lighting"]["vs_reference_pooled"]["lost"] +
                g["seg-k10"]["eval-lighting"]["vs_reference_pooled"]["won"] else ""), n, recipe,
             "yes" if seg_keeps else "**no**")]


def _claims_5_2(root: Path) -> list[tuple]:
    docs = _by_seed(root, "table-5.2-small")
    if not docs:
        return []
    pols = {n: [_flat(d)[n] for d in docs] for n in ("smooth", "grid")}
    n_ep = pols["smooth"][0]["episodes"]
    fig, verdict = _beats(pols["smooth"], pols["grid"])
    sc = docs[0]["scores"]["scores"]
    first = all(sc["smooth"][k] >= sc["grid"][k] for k in ("smoothness", "coverage", "diversity", "error_handling"))
    return [("good (`smooth`) data train a better policy than bad (`grid`) data (Table 5.2)", "74.5 vs 71.0 %",
             f"{fig}, {n_ep} episodes per seed", len(docs), "current defaults", verdict),
            ("the quality scores rank the good data above the bad (Table 5.2)", "smoothness 63.2 vs 53.8",
             f"smoothness {sc['smooth']['smoothness']:.1f} vs {sc['grid']['smoothness']:.1f}"
             + (" (every score ranks `smooth` first)" if first else ""), "–", "current defaults",
             "yes" if sc["smooth"]["smoothness"] > sc["grid"]["smoothness"] else "**no**")]


def _claims_quality(root: Path) -> list[tuple]:
    d = _quality_study(root)
    c = d["correlations"]

    def rho(k):
        return f"{c[k]['rho']:+.2f} [{c[k]['ci95'][0]:+.2f}, {c[k]['ci95'][1]:+.2f}]"
    ok = [k for k in ("smoothness", "coverage", "diversity", "error_handling")
          if c[k]["rho"] is not None and c[k]["ci95"][0] > 0]
    return [("the quality scores predict which data train the better policy (Table 5.2)", "implied",
             f"over {len(d['stores'])} stores (docs/data-quality.md), ρ with success: smoothness {rho('smoothness')}, "
             f"coverage {rho('coverage')}, diversity {rho('diversity')}, error handling {rho('error_handling')}; "
             f"the number of demonstrations {rho('episodes')}", len(d["training_seeds"]),
             "current defaults, 3000 steps",
             f"yes for {', '.join(ok)}" if ok else "**no**: no score's interval lies above 0")]


def _claims_5_4(root: Path) -> list[tuple]:
    docs = _by_seed(root, "table-5.4-defaults-small")
    if not docs:
        return []
    flat = [_flat(d) for d in docs]
    teachers = [f["teacher-K10"] for f in flat]
    n, recipe = len(docs), "current defaults"

    def col(name):
        return [f[name] for f in flat]

    def fails(name, seed_fig, what):
        k = _kept(col(name), teachers)
        return (what, seed_fig, f"{_ms(col(name))} ({100 * k:.0f} % of the teacher's {_ms(teachers)})", n, recipe,
                "yes" if k < 0.5 else "**no**")

    def keeps(name, seed_fig, what, also=None):
        k = _kept(col(name), teachers)
        extra = "" if also is None else \
            f"; dpkit's student {_ms(col(also))} ({100 * _kept(col(also), teachers):.0f} %)"
        return (what, seed_fig, f"{_ms(col(name))} ({100 * k:.0f} %){extra}", n, recipe, "yes" if k >= 0.9 else "**no**")
    fig, verdict = _beats(col("dest2-c2-K2"), col("dest2-c1-K2"))
    return [fails("original-K2", "10.1 %", "the undistilled teacher fails at 2 steps (Table 5.4)"),
            keeps("dest3-K2", "70.2 of 74.5 % (94 %)",
                  "progressive distillation (Dest3) keeps the teacher's success at 2 steps (Table 5.4)",
                  also="student-K2"),
            ("combined schedule config 2 beats config 1 (Table 5.4)", "50.2 vs 35.8 %", fig, n, recipe, verdict)]


def _claims_5_5(root: Path) -> list[tuple]:
    docs = _by_seed(root, "table-5.5-small")
    if not docs:
        return []
    evs = [_steps(d) for d in docs]
    sync = [_t55_mode(e, "sync") for e in evs]
    free = [e["tc-free"]["teacher-K10-no-latency"] for e in evs]
    n, recipe = len(docs), "current defaults, sync"

    def col(name):
        return [s[name] for s in sync]
    k1 = _kept(col("teacher-K1"), free)
    ones = max(("student-1-step", "dest3-1-step", "consistency-1"), key=lambda nm: _mean(col(nm)))
    lift_fig, lift = _beats(col("dest3-1-step"), col("teacher-K1"))
    two_fig, two = _beats(col("dest3-2-steps"), col("dest3-1-step"))
    ours_fig, _ = _beats(col("student-2-steps"), col("student-1-step"))
    win_fig, win = _beats(col(ones), col("teacher-K10"))
    return [("the undistilled teacher fails at 1 step (Table 5.5)", "0.6 %",
             f"{_ms(col('teacher-K1'))} ({100 * k1:.0f} % of the teacher's {_ms(free)} at K = 10 without latency)",
             n, recipe, "yes" if k1 < 0.5 else "**no**"),
            ("time-critical: distillation (Dest3) lifts the 1-step policy (Table 5.5)", "26.5 vs 0.6 %",
             f"Dest3 vs the undistilled teacher at 1 step: {lift_fig}; dpkit's student {_ms(col('student-1-step'))}",
             n, recipe, lift),
            ("time-critical: the distilled 2-step student beats the 1-step one (Table 5.5)", "57.7 vs 26.5 %",
             f"Dest3: {two_fig}; dpkit's student: {ours_fig}", n, recipe, two),
            ("time-critical: a fast policy beats the K = 10 teacher once thinking costs time (the seed's premise)", "–",
             f"best 1-step student ({ones}) vs the teacher at K = 10: {win_fig}", n, recipe, win)]


def claims(root: Path) -> str:
    """docs/results.md's opening table: the seed's claims, its figures, ours, and the verdict by
    the rules above (the rules are printed under the table)."""
    rows = _claims_5_1(root) + _claims_5_2(root) + _claims_quality(root) + _claims_5_4(root) + _claims_5_5(root)
    lines = ["| claim (seed) | seed | ours | seeds | recipe | agrees? |", "|---|---|---|---|---|---|"]
    lines += [f"| {c} | {s} | {o} | {n} | {r} | {v} |" for c, s, o, n, r, v in rows]
    return "\n".join(lines) + "\n"


def generic_toy(root: Path) -> str:
    """docs/generic-envs.md's worked example (benchmarks/generic_toy.py)."""
    d = _load(root, "generic_toy.json")
    r = d["rows"]
    lines = ["| policy | success | 95 % CI | mean steps (successful) |", "|---|---|---|---|"]
    for key, label in (("policy-dict", "trained, Dict env (`eval`)"),
                       ("policy-box", "trained, Box env through the obs mapping (`eval-box`)"),
                       ("zero", "zero action (`--expert zero`)"), ("random", "random action (`--expert random`)"),
                       ("expert", "scripted expert"),
                       ("short-sample", f"x₀ prediction, narrow U-Net, {d['short_steps']} steps"),
                       ("short-epsilon", f"ε prediction, narrow U-Net, {d['short_steps']} steps")):
        x = r[key]
        steps = x.get("trajectory_steps_success")
        lines.append(f"| {label} | {x['successes']} / {x['episodes']} ({_pct(x['success_rate'])} %) | "
                     f"{_pct(x['ci95'][0])}–{_pct(x['ci95'][1])} % | {'—' if steps is None else f'{steps:.1f}'} |")
    return "\n".join(lines) + "\n"


def engines(root: Path) -> str:
    """docs/engines.md: eager vs the exported ONNX graph, chunk latency at batch 1 (benchmarks/engines.py)."""
    d = _load(root, "engines_cpu.json")
    extra = [e for e in ("compile", "bf16") if all(f"{e}_ms" in r for r in d["rows"])]
    label = {"compile": "torch.compile (ms)", "bf16": "eager, bf16 autocast (ms)"}
    lines = ["| policy | parameters | K | eager (ms) | ONNX Runtime (ms) | eager / ONNX | "
             + "".join(f"{label[e]} | " for e in extra) + "eager U-Net forward (ms) | max abs action diff, ONNX"
             + "".join(f" / {e}" for e in extra) + " |", "|---|---|---|---|---|---|" + "---|" * len(extra) + "---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['preset']} {r['obs'].replace('+', ' + ')} | {r['parameters'] / 1e6:.2f} M | {r['steps']} | "
                     f"{r['eager_ms']:.2f} | {r['onnx_ms']:.2f} | {r['speedup']:.2f}× | "
                     + "".join(f"{r[f'{e}_ms']:.2f} | " for e in extra) + f"{r['eager_unet_forward_ms']:.2f} | "
                     f"{r['parity_max_abs_diff']:.0e}" + "".join(f" / {r[f'{e}_max_abs_diff']:.0e}" for e in extra) + " |")
    if "compile" in extra:
        firsts = [r["compile_first_call_s"] for r in d["rows"] if r.get("compile_first_call_s") is not None]
        if firsts:
            lines.append(f"\ntorch.compile's first call (compiling, not timed above): "
                         f"{min(firsts):.0f}–{max(firsts):.0f} s per policy and K.")
    tiny = next((r for r in d["rows"] if r["preset"] == "tiny" and r["steps"] == 1), None)
    if tiny:
        ok = tiny["speedup"] >= 3
        lines.append(f"\nGoal (issue 28): the tiny 1-step chunk ≥ 3× faster than eager in the same run: "
                     f"**{'met' if ok else 'missed'}** ({tiny['speedup']:.2f}×; {d['threads']} threads, median of "
                     f"{d['runs']} calls × 3 alternating rounds).")
    return "\n".join(lines) + "\n"


def precision(root: Path) -> str:
    """docs/engines.md: --precision's effect on success and chunk time, paired on the same episodes
    (benchmarks/precision.py)."""
    d = _load(root, "precision.json")
    lines = ["| policy | K | precision | success [95 % CI] | vs fp32: won / lost alone, p |",
             "|---|---|---|---|---|"]
    for r in d["rows"]:
        v = r.get("vs_fp32")
        lines.append(f"| {r['policy']} | {r['steps']} | {r['precision']} | {_pct(r['success_rate'])} "
                     f"[{_pct(r['ci95'][0])}, {_pct(r['ci95'][1])}] | "
                     + (f"{v['a_only']} / {v['b_only']}, p = {_p(v['p_value'])}" if v else "–") + " |")
    lines.append(f"\n{d['episodes']} seeded episodes per row (seed {d['seed']}, the same for every precision), "
                 f"on the {d['device'].upper()}, one training seed per policy.")
    return "\n".join(lines) + "\n"


def vs_lerobot(root: Path) -> str:
    """docs/engines.md: dpkit's engines against LeRobot 0.6.1 at the chi2023 size, one run (benchmarks/vs_lerobot.py)."""
    d = _load(root, "vs_lerobot.json")
    lr, dp = d["lerobot"], d["dpkit"]
    ks = sorted({int(k[1:-3]) for k in lr if k.startswith("k") and k.endswith("_ms")}, reverse=True)
    lines = ["| chunk at batch 1 | " + " | ".join(f"K = {k}" for k in ks) + " |", "|---|" + "---|" * len(ks)]
    for label, row in (("dpkit, eager PyTorch", dp["eager"]), ("dpkit, exported ONNX graph", dp["onnx"]),
                       (f"LeRobot 0.6.1 (torch {lr['torch']})", lr)):
        lines.append(f"| {label} | " + " | ".join(f"{row[f'k{k}_ms']:.1f} ms" if f"k{k}_ms" in row else "–"
                                                 for k in ks) + " |")
    lines.append(f"| training at batch 64 | dpkit {dp['train_samples_per_s']:.1f} samples/s, LeRobot "
                 f"{lr['train_samples_per_s']:.1f} |" + " |" * (len(ks) - 1))
    r = d["ratios"]
    goals = [("dpkit's fastest 1-step chunk ≤ 0.6 × LeRobot's 1-step", r["fastest_k1_over_lerobot_k1"] <= 0.6,
              f"{r['fastest_k1_over_lerobot_k1']:.2f} ×"),
             ("≥ 100 × below LeRobot's 100-step", r["lerobot_k100_over_fastest_k1"] >= 100,
              f"{r['lerobot_k100_over_fastest_k1']:.0f} ×"),
             ("≥ 10 × below its 10-step", r["lerobot_k10_over_fastest_k1"] >= 10, f"{r['lerobot_k10_over_fastest_k1']:.0f} ×"),
             ("training samples/s ≥ 1.5 × LeRobot's", r["train_dpkit_over_lerobot"] >= 1.5,
              f"{r['train_dpkit_over_lerobot']:.2f} ×")]
    lines.append(f"\nGoals (issue 28; {d['threads']} threads, median of {d['rounds']} alternating rounds): "
                 + "; ".join(f"{w}: **{'met' if ok else 'missed'}** ({fig})" for w, ok, fig in goals) + ".")
    return "\n".join(lines) + "\n"


RENDERERS = {"defaults-ablation": ablation("defaults_ablation.json"),
             "execution-horizon": ablation("execution_horizon.json"),
             "defaults-screen": ablation("defaults_screen.json"),
             "batch-screen": ablation("batch_screen.json"),
             "distill-screen": ablation("distill_screen.json"),
             "quickstart-expert": ablation("quickstart_expert.json"),
             "quickstart-grid-student": ablation("quickstart_grid_student.json"),
             "quickstart-distill-budget": ablation("quickstart_distill_budget.json"),
             "peer-lerobot": peer("peer_lerobot.json", "peer_latency.json", "dpkit default (tiny, x0, ee_rel)"),
             "peer-lerobot-500": peer("peer_lerobot_500.json", "peer_latency_500.json",
                                      "dpkit default (tiny, x0, ee_rel, lr 1e-3)"),
             "peer-lerobot-lander": peer("peer_lerobot_lander.json", "peer_latency_lander.json",
                                         "dpkit default (tiny, x0)"),
             "state-goal": state_goal,
             "state-goal-screen": ablation("state_goal_screen.json", times=True),
             "state-goal-inference": ablation("state_goal_inference.json", times=True),
             "state-goal-even": ablation("state_goal_even.json", times=True),
             "state-goal-even-inference": ablation("state_goal_even_inference.json", times=True),
             "cube-size": cube_size,
             "distill-rgb": distill_rgb,
             "colour-shift-3seed": colour_shift,
             "state-goal-failures": failures("state_goal_failures.json"),
             "table-5.5": table_5_5,
             "quality-stores": quality_stores,
             "table-5.1": table_5_1,
             "rgb-goal": rgb_goal,
             "table-5.2": table_5_2,
             "table-5.4": table_5_4,
             "claims": claims,
             "generic-toy": generic_toy,
             "engines": engines,
             "vs-lerobot": vs_lerobot,
             "precision": precision,
             "quality-correlations": quality_correlations,
             "quality-correlations-heldout": lambda root: quality_correlations(root, "quality_vs_success_heldout.json"),
             "heldout": heldout}


def docs(root: Path) -> list[Path]:
    return [root / "README.md"] + sorted((root / "docs").glob("*.md"))


def render_text(text: str, root: Path, where: str) -> tuple[str, list[str]]:
    """(text with every block rendered, names of the blocks that changed)."""
    changed: list[str] = []

    def sub(m: re.Match) -> str:
        name = m.group(2)
        if name not in RENDERERS:
            raise SystemExit(f"error: {where}: unknown rendered block '{name}' (known: {', '.join(RENDERERS)})")
        body = RENDERERS[name](root)
        if body != m.group(3):
            changed.append(name)
        return m.group(1) + body + m.group(4)

    return BLOCK.sub(sub, text), changed


def main(argv: list[str] | None = None, root: Path = ROOT) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="change nothing; exit 1 where a doc differs from its file")
    args = ap.parse_args(argv)
    stale, blocks = [], 0
    for path in docs(root):
        if not path.is_file():
            continue
        text = path.read_text()
        blocks += len(BLOCK.findall(text))
        new, changed = render_text(text, root, str(path.relative_to(root)))
        for name in changed:
            stale.append(f"{path.relative_to(root)}: table '{name}' differs from its results file")
        if changed and not args.check:
            path.write_text(new)
    if args.check:
        for line in stale:
            print(line, file=sys.stderr)
        print(f"{blocks} rendered tables, {len(stale)} differ from their results files")
        return 1 if stale else 0
    print(f"{blocks} rendered tables, {len(stale)} rewritten")
    return 0


if __name__ == "__main__":
    sys.exit(main())
