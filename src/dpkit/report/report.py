"""``dpkit report``: compare evaluation results in Markdown and one self-contained HTML page.

The table follows the seed's layout (Tables 5.1-5.5): one row per metric, one column
per policy, the best value of each row in bold. Figures (success rates with 95 %
intervals, the trajectory plots of each evaluation) are embedded as base64 PNG, so
the HTML file can be mailed or archived on its own. Policies trained with several
seeds (names differing only in ``seed-<s>``, dpkit.eval.seeds) get the mean and spread
across seeds beside their intervals, and a table of their own.

The page opens with a summary (the best policy by success, its Wilson interval against
the runner-up's, its time per chunk). Episode videos of an evaluation
(``dpkit eval --videos N``, :mod:`dpkit.eval.video`) are shown as ``<video>`` elements
with their posters: copied into ``OUT/videos/`` and linked (move the report folder as a
whole), or with ``self_contained`` inlined as base64 data URIs.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

from dpkit.config import DpkitError, save_config
from dpkit.eval.seeds import seed_groups
from dpkit.outputs import check_output, prepare_output
from dpkit.report.figures import report_figures


@dataclass
class ReportConfig:
    """Markdown + HTML report comparing evaluation results."""

    results: list[str] = field(default_factory=list)
    out: str = ""
    title: str = "dpkit evaluation report"
    # `dpkit score` outputs (dirs or scores.json): a policy trained on a scored store
    # gets that store's data-quality scores as rows beside its success rate.
    scores: list[str] = field(default_factory=list)
    overwrite: bool = False          # replace an earlier report in --out (only one dpkit wrote)
    # Episode videos inlined in report.html as base64 (one file to mail; large); default:
    # copied into OUT/videos/ and linked.
    self_contained: bool = False

    def validate(self) -> None:
        if not self.results:
            raise DpkitError("report needs at least one evaluation directory (or summary.json)")
        if not self.out:
            raise DpkitError("report needs --out DIR")


# (label, getter, better: "high" | "low" | None, format)
def _get(path):
    def f(p):
        v = p
        for k in path:
            if not isinstance(v, dict) or v.get(k) is None:
                return None
            v = v[k]
        return v
    return f


def _dist(key):
    def f(p):
        d = p.get("distillation") or {}
        v = d.get(key)
        if v is not None and key == "seconds":
            return v / 60.0
        return v
    return f


def _vary(key):
    def f(p):
        if key not in p:
            return None                      # a summary from before variations existed
        return ",".join(p[key]) or "none"
    return f


ROWS = [
    ("Success rate [%]", lambda p: 100 * p["success_rate"], "high", "{:.1f}"),
    ("95 % CI [%]", lambda p: p["ci95"], None, "ci"),
    ("Across training seeds: mean ± sd [%]", _get(["_seeds"]), None, "seeds"),
    ("Variations (evaluation)", _vary("vary"), None, "{}"),
    ("Variations (training data)", _vary("train_vary"), None, "{}"),
    ("Episodes", _get(["episodes"]), None, "{:d}"),
    ("Denoising steps K", _get(["steps"]), None, "{}"),
    ("Mean inference time per chunk [ms]", _get(["latency_ms", "mean"]), "low", "{:.1f}"),
    ("p95 inference time [ms]", _get(["latency_ms", "p95"]), "low", "{:.1f}"),
    ("Inference time, batch 1 [ms]", _get(["latency_batch1_ms", "median"]), "low", "{:.1f}"),
    ("Time per call charged to the simulated clock [ms]", _get(["sim_latency_ms", "mean"]), "low", "{:.1f}"),
    ("Robot held for calls per episode, simulated [s]",
     lambda p: p.get("held_s") if p.get("sim_latency_ms") else None, "low", "{:.2f}"),
    ("Mean episode time, simulated [s]", _get(["episode_sim_s"]), "low", "{:.2f}"),
    ("Mean episode time, wall [s]", _get(["episode_wall_s"]), "low", "{:.2f}"),
    ("Mean trajectory length [steps]", _get(["trajectory_steps"]), "low", "{:.0f}"),
    ("Executed steps per second", _get(["steps_per_second"]), "high", "{:.0f}"),
    ("Parameters", _get(["parameters"]), None, "{:,}"),
    ("Checkpoint size [MB]", _get(["checkpoint_mb"]), None, "{:.1f}"),
    ("Training loss", _get(["train_loss"]), None, "{:.5f}"),
    ("Training data", _get(["_quality", "store"]), None, "{}"),
    ("Data quality: smoothness", _get(["_quality", "smoothness"]), "high", "{:.1f}"),
    ("Data quality: coverage", _get(["_quality", "coverage"]), "high", "{:.1f}"),
    ("Data quality: diversity", _get(["_quality", "diversity"]), "high", "{:.1f}"),
    ("Data quality: error handling", _get(["_quality", "error_handling"]), "high", "{:.1f}"),
    ("Distillation time [min]", _dist("seconds"), "low", "{:.2f}"),
    ("Distillation loss", _dist("final_loss"), None, "{:.5f}"),
]


def load_results(paths: list[str]) -> list[dict]:
    policies = []
    for p in paths:
        path = Path(p)
        f = path / "summary.json" if path.is_dir() else path
        if not f.is_file():
            raise DpkitError(f"no summary.json in {p}")
        try:
            doc = json.loads(f.read_text())
        except ValueError as exc:
            raise DpkitError(f"cannot read {f}: {exc}") from None
        if doc.get("format") != "dpkit-eval" or "policies" not in doc:
            raise DpkitError(f"{f} is not a dpkit evaluation summary")
        for pol in doc["policies"]:
            pol = dict(pol)
            pol["_dir"] = str(f.parent)
            policies.append(pol)
    names = [p["name"] for p in policies]
    for i, p in enumerate(policies):          # disambiguate equal names from different results
        if names.count(p["name"]) > 1:
            p["name"] = f"{p['name']} ({Path(p['_dir']).name})"
    return policies


def attach_quality(policies: list[dict], scores: list[str]) -> None:
    """Give every policy whose training store was scored that store's dataset scores
    (``_quality``); the store is read from the policy's checkpoint (a student's is its
    teacher's)."""
    by_store = {}
    for s in scores:
        f = Path(s) / "scores.json" if Path(s).is_dir() else Path(s)
        if not f.is_file():
            raise DpkitError(f"no scores.json in {s} (run dpkit score)")
        for name, entry in json.loads(f.read_text()).get("stores", {}).items():
            by_store[str(Path(entry["store"]).resolve())] = {"store": name, **entry["dataset"]}
    for p in policies:
        meta_path = Path(p.get("checkpoint", "")) / "policy.json"
        if not meta_path.is_file():
            continue
        store = (json.loads(meta_path.read_text()).get("dataset") or {}).get("path")
        quality = by_store.get(str(Path(store).resolve())) if store else None
        if quality is not None:
            p["_quality"] = quality


def _fmt(value, fmt: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if fmt == "ci":
        return f"{100 * value[0]:.1f}–{100 * value[1]:.1f}"
    if fmt == "seeds":
        return f"{100 * value['success_mean']:.1f} ± {100 * value['success_std']:.1f} (n={value['n']})"
    try:
        return fmt.format(value)
    except (ValueError, TypeError):
        return str(value)


def table(policies: list[dict]) -> list[list[tuple[str, bool]]]:
    """Rows of (text, is_best) cells; the first cell of each row is the label."""
    rows = []
    for label, get, better, fmt in ROWS:
        values = [get(p) for p in policies]
        if all(v is None or v == "none" for v in values):     # "none": no policy was varied
            continue
        best = None
        nums = [v for v in values if isinstance(v, (int, float)) and not (isinstance(v, float) and math.isnan(v))]
        if better and len(nums) > 1 and len(set(nums)) > 1:
            best = max(nums) if better == "high" else min(nums)
        rows.append([(label, False)] + [(_fmt(v, fmt), best is not None and v == best) for v in values])
    return rows


def attach_seed_groups(policies: list[dict]) -> list[dict]:
    """Seed groups (dpkit.eval.seeds) of the loaded policies; every member gets its
    group's statistics as ``_seeds`` for the table."""
    groups = seed_groups(policies)
    by_name = {p["name"]: p for p in policies}
    for g in groups:
        for member in g["members"]:
            by_name[member]["_seeds"] = g
    return groups


def seed_table(groups: list[dict]) -> list[list[str]]:
    head = ["Policy (all seeds)", "Seeds", "Success mean ± sd [%]", "Range [%]",
            "95 % CI of the mean [%]", "Pooled episodes", "Pooled Wilson 95 % CI [%]"]
    rows = [head]
    for g in groups:
        rows.append([g["name"], ", ".join(map(str, g["seeds"])),
                     f"{100 * g['success_mean']:.1f} ± {100 * g['success_std']:.1f}",
                     f"{100 * g['success_min']:.1f}–{100 * g['success_max']:.1f}",
                     _fmt(g["seed_ci95"], "ci"), str(g["episodes"]), _fmt(g["pooled_ci95"], "ci")])
    return rows


def _chunk_ms(p: dict):
    return (p.get("latency_ms") or {}).get("mean")


def summary(policies: list[dict]) -> list[tuple[str, str]]:
    """The first screen: (question, answer) for "which policy is best", "how sure are we"
    and "how fast is it". Best by success rate; equal rates: the faster one."""
    if not policies:
        return []
    inf = float("inf")
    ranked = sorted(policies, key=lambda p: (-p["success_rate"], _chunk_ms(p) if _chunk_ms(p) is not None else inf))
    best = ranked[0]
    lo, hi = best["ci95"]
    n = best.get("episodes")
    out = [("Best policy", f"{best['name']}: success {100 * best['success_rate']:.1f} % (95 % Wilson interval "
                           f"{_fmt(best['ci95'], 'ci')} %" + (f", {n} episodes)" if n else ")"))]
    if len(ranked) > 1:
        second = ranked[1]
        gap = 100 * (best["success_rate"] - second["success_rate"])
        overlap = second["ci95"][1] >= lo
        verdict = ("the intervals overlap: with these episodes the lead is not established (evaluate more "
                   "episodes, or compare on the same episodes)") if overlap else \
            "the intervals do not overlap: the lead is clear"
        other = f"{second['name']} ({100 * second['success_rate']:.1f} %, {_fmt(second['ci95'], 'ci')} %)"
        lead = f"{gap:.1f} points ahead of {other}" if gap > 0 else f"level with {other}, and the faster"
        out.append(("How sure", f"{lead}; {verdict}."))
    else:
        out.append(("How sure", f"the only policy here; its interval is {100 * (hi - lo):.1f} points wide."))
    ms = _chunk_ms(best)
    if ms is None:
        out.append(("How fast", "no inference time recorded."))
    else:
        p95 = (best.get("latency_ms") or {}).get("p95")
        b1 = (best.get("latency_batch1_ms") or {}).get("median")
        text = f"{ms:.1f} ms per chunk (mean" + (f", p95 {p95:.1f} ms" if p95 is not None else "") + ")"
        if b1 is not None:
            text += f", {b1:.1f} ms at batch 1"
        timed = [p for p in policies if _chunk_ms(p) is not None]
        fastest = min(timed, key=_chunk_ms)
        if fastest is not best and _chunk_ms(fastest) < ms:
            text += (f"; the fastest is {fastest['name']}, {_chunk_ms(fastest):.1f} ms at "
                     f"{100 * fastest['success_rate']:.1f} % success")
        out.append(("How fast", text + "."))
    seen = [p for p in policies if (p.get("training_starts") or {}).get("on_training_starts")]
    if seen:                 # evaluated partly on the starts of the policy's own demonstrations
        parts = []
        for p in seen:
            t = p["training_starts"]
            rest = (f"{100 * t['heldout_success_rate']:.1f} % on the other {t['heldout_episodes']}"
                    if t["heldout_episodes"] else "none held out")
            parts.append(f"{p['name']}: {t['on_training_starts']} of {p['episodes']} episodes, {rest}")
        out.append(("Held out?", "some episodes start where a training demonstration started (the evaluation's "
                                 "--seed is the recording's): " + "; ".join(parts) + "."))
    return out


def collect_videos(policies: list[dict], out: Path, inline: bool) -> list[tuple[str, list[dict]]]:
    """Per policy with episode videos (``<eval>/<policy>/videos``): each video's ``src``,
    ``poster`` and caption; copied into ``out/videos/<policy>/`` and linked relatively, or
    with ``inline`` as base64 data URIs."""
    from dpkit.eval.episodes import read_episodes
    from dpkit.eval.video import videos_in
    found = []
    for p in policies:
        pdir = Path(p["_dir"]) / p["name"].split(" (")[0]
        files = videos_in(pdir / "videos")
        if not files:
            continue
        outcome = {r["episode"]: r.get("success") for r in read_episodes(pdir / "episodes.jsonl")}
        slug = re.sub(r"[^A-Za-z0-9_.@+-]", "_", p["name"])
        items = []
        for f in files:
            poster = f.with_suffix(".png")
            if inline:
                src = "data:video/mp4;base64," + base64.b64encode(f.read_bytes()).decode()
                post = ("data:image/png;base64," + base64.b64encode(poster.read_bytes()).decode()
                        if poster.is_file() else "")
            else:
                dest = out / "videos" / slug
                dest.mkdir(parents=True, exist_ok=True)
                shutil.copy2(f, dest / f.name)
                src = f"videos/{slug}/{f.name}"
                post = ""
                if poster.is_file():
                    shutil.copy2(poster, dest / poster.name)
                    post = f"videos/{slug}/{poster.name}"
            episode = int(f.stem.split("-")[-1])
            ok = outcome.get(episode)
            caption = f"episode {episode}" + ("" if ok is None else (": success" if ok else ": failure"))
            items.append({"src": src, "poster": post, "caption": caption})
        found.append((p["name"], items))
    return found


SEED_NOTE = ("Policies whose names differ only in a seed-<s> token are one policy trained with "
             "several seeds. The t interval of the mean says what another training seed would give; "
             "the pooled Wilson interval counts all episodes together and ignores the spread between seeds.")


def write_report(cfg: ReportConfig) -> dict:
    check_output(cfg.out, "report", cfg.overwrite, inputs=[*cfg.results, *cfg.scores])
    policies = load_results(cfg.results)
    attach_quality(policies, cfg.scores)
    out = prepare_output(cfg.out, "report", cfg.overwrite, inputs=[*cfg.results, *cfg.scores])
    groups = attach_seed_groups(policies)
    seeds = seed_table(groups) if groups else []
    rows = table(policies)
    figs = report_figures(policies, out, groups)
    names = [p["name"] for p in policies]
    top = summary(policies)
    videos = collect_videos(policies, out, cfg.self_contained)
    # Markdown
    md = [f"# {cfg.title}", ""] + [f"- **{q}**: {a}" for q, a in top] + [""]
    md += ["| Metric | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for row in rows:
        md.append("| " + " | ".join(f"**{t}**" if best else t for t, best in row) + " |")
    md += ["", "Best value per row in bold (where a direction is meaningful).", ""]
    if seeds:
        md += ["## Across training seeds", "", "| " + " | ".join(seeds[0]) + " |",
               "|---|" + "---|" * (len(seeds[0]) - 1)]
        md += ["| " + " | ".join(r) + " |" for r in seeds[1:]]
        md += ["", SEED_NOTE, ""]
    if videos:
        md += ["## Episode videos", ""]
        for name, items in videos:
            links = ", ".join(f"[{v['caption']}]({v['src']})" if not v["src"].startswith("data:") else v["caption"]
                              for v in items)
            md += [f"- {name}: {links}"]
        md += [""]
    for caption, f in figs:
        md += [f"![{caption}]({os.path.relpath(f.resolve(), out.resolve())})", ""]   # movable with its runs
    (out / "report.md").write_text("\n".join(md))
    # HTML, self-contained
    head = "".join(f"<th>{html.escape(n)}</th>" for n in names)
    body = []
    for row in rows:
        cells = [f"<th scope='row'>{html.escape(row[0][0])}</th>"]
        cells += [f"<td>{'<b>' + html.escape(t) + '</b>' if best else html.escape(t)}</td>" for t, best in row[1:]]
        body.append("<tr>" + "".join(cells) + "</tr>")
    seed_html = ""
    if seeds:
        head_s = "".join(f"<th>{html.escape(c)}</th>" for c in seeds[0])
        body_s = "".join("<tr><th scope='row'>" + html.escape(r[0]) + "</th>"
                         + "".join(f"<td>{html.escape(c)}</td>" for c in r[1:]) + "</tr>" for r in seeds[1:])
        seed_html = (f"<h2>Across training seeds</h2><table id=\"seeds\"><thead><tr>{head_s}</tr></thead>"
                     f"<tbody>{body_s}</tbody></table><p>{html.escape(SEED_NOTE)}</p>")
    summary_html = ("<div id=\"summary\">" + "".join(f"<p><b>{html.escape(q)}</b>: {html.escape(a)}</p>"
                                                     for q, a in top) + "</div>") if top else ""
    video_html = ""
    if videos:
        parts = []
        for name, items in videos:
            clips = "".join("<figure class='video'><video controls preload='metadata' width='256' height='256'"
                            + (f" poster='{html.escape(v['poster'])}'" if v["poster"] else "")
                            + f" src='{html.escape(v['src'])}'></video>"
                            f"<figcaption>{html.escape(v['caption'])}</figcaption></figure>" for v in items)
            parts.append(f"<h3>{html.escape(name)}</h3><div class='videos'>{clips}</div>")
        video_html = "<h2>Episode videos</h2>" + "".join(parts)
    imgs = []
    for caption, f in figs:
        data = base64.b64encode(f.read_bytes()).decode()
        imgs.append(f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,{data}'>"
                    f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(cfg.title)}</title>
<style>
body{{font-family:system-ui,sans-serif;margin:2em;max-width:1200px}}
table{{border-collapse:collapse;margin:1em 0}} th,td{{border:1px solid #bbb;padding:4px 10px;text-align:right}}
th[scope=row]{{text-align:left;background:#f4f4f4}} thead th{{background:#e8eef7}}
figure{{display:inline-block;margin:1em}} img{{max-width:100%}} figcaption{{font-size:0.9em;color:#444}}
#summary{{border:2px solid #4a78c2;background:#eef3fb;padding:0.4em 1em;margin:1em 0;font-size:1.05em}}
figure.video{{margin:0.5em}} video{{background:#222}}
</style></head><body>
<h1>{html.escape(cfg.title)}</h1>
{summary_html}
<table id="results"><thead><tr><th>Metric</th>{head}</tr></thead><tbody>
{''.join(body)}
</tbody></table>
<p>Best value per row in bold. Success rates carry 95 % Wilson intervals.</p>
{video_html}
{seed_html}
{''.join(imgs)}
</body></html>
"""
    (out / "report.html").write_text(page)
    save_config(cfg, out / "report_config.yaml")
    return {"markdown": str(out / "report.md"), "html": str(out / "report.html"), "policies": names,
            "figures": len(figs), "seed_groups": groups, "videos": sum(len(items) for _, items in videos)}
