"""Reports: table in the seed's layout, self-contained HTML, rendered in headless Chromium."""

import json
import shutil
import subprocess

import pytest

from conftest import run_cli
from dpkit.report.report import ReportConfig, write_report


def _summary(path, name, rate, latency, ci95=None):
    path.mkdir(parents=True)
    pol = {"name": name, "success_rate": rate, "ci95": ci95 or [rate - 0.05, rate + 0.05], "episodes": 100,
           "successes": int(100 * rate), "steps": 10, "latency_ms": {"mean": latency, "median": latency,
                                                                       "p95": latency * 1.2},
           "trajectory_steps": 150.0, "parameters": 1000, "checkpoint_mb": 1.5, "train_loss": 0.01}
    (path / "summary.json").write_text(json.dumps({"format": "dpkit-eval", "policies": [pol]}))


def test_table_marks_best_and_html_is_self_contained(tmp_path):
    _summary(tmp_path / "a", "teacher", 0.8, 30.0)
    _summary(tmp_path / "b", "student", 0.7, 5.0)
    r = write_report(ReportConfig(results=[str(tmp_path / "a"), str(tmp_path / "b")], out=str(tmp_path / "rep")))
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| Success rate [%] | **80.0** | 70.0 |" in md
    assert "| Mean inference time per chunk [ms] | 30.0 | **5.0** |" in md
    assert "](success.png)" in md and "](/" not in md          # relative: the folder can be moved
    html = (tmp_path / "rep" / "report.html").read_text()
    assert "<table id=\"results\">" in html and "data:image/png;base64," in html
    assert "src='http" not in html and 'src="http' not in html
    assert r["figures"] >= 1


def test_report_of_a_policy_that_never_succeeds(tmp_path):
    """0 successes, with an interval whose lower end rounded a hair above 0 (summaries
    written before the Wilson ends were made exact): the report still draws its bars."""
    _summary(tmp_path / "a", "teacher", 0.22, 30.0)
    _summary(tmp_path / "b", "broken", 0.0, 5.0, ci95=[6.938893903907228e-18, 0.0713])
    r = write_report(ReportConfig(results=[str(tmp_path / "a"), str(tmp_path / "b")], out=str(tmp_path / "rep")))
    assert r["figures"] >= 1 and (tmp_path / "rep" / "success.png").stat().st_size > 0


def test_report_cli_errors(tmp_path, capsys):
    code, _, err = run_cli(["report", str(tmp_path / "nothing"), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "no summary.json" in err


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium not installed (.ci/run installs it)")
def test_html_renders_in_headless_chromium(tmp_path):
    _summary(tmp_path / "a", "teacher", 0.8, 30.0)
    write_report(ReportConfig(results=[str(tmp_path / "a")], out=str(tmp_path / "rep")))
    page = (tmp_path / "rep" / "report.html").resolve()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(["chromium", *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True,
                         timeout=60).stdout
    assert "<table id=\"results\">" in dom and "Success rate" in dom and dom.count("<img") >= 1
    shot = tmp_path / "shot.png"
    subprocess.run(["chromium", *flags, f"--screenshot={shot}", "--window-size=1200,900", page.as_uri()],
                   capture_output=True, timeout=60)
    assert shot.exists() and shot.stat().st_size > 5000


def test_report_puts_data_quality_beside_success(tmp_path):
    """A policy trained on a scored store gets that store's scores as rows; one whose
    store was not scored gets a dash."""
    for name, rate, store in [("good", 0.7, "smooth.zarr"), ("bad", 0.4, "grid.zarr"), ("other", 0.5, "x.zarr")]:
        _summary(tmp_path / name, name, rate, 10.0)
        ckpt = tmp_path / "ckpt" / name
        ckpt.mkdir(parents=True)
        (ckpt / "policy.json").write_text(json.dumps({"dataset": {"path": str(tmp_path / store)}}))
        doc = json.loads((tmp_path / name / "summary.json").read_text())
        doc["policies"][0]["checkpoint"] = str(ckpt)
        (tmp_path / name / "summary.json").write_text(json.dumps(doc))
    scores = {"stores": {s: {"store": str(tmp_path / f"{s}.zarr"),
                             "dataset": {"smoothness": sm, "coverage": 100.0, "diversity": 66.0, "error_handling": eh},
                             "episodes": []}
                         for s, sm, eh in [("smooth", 70.3, 25.9), ("grid", 32.9, 21.3)]}}
    (tmp_path / "scores").mkdir()
    (tmp_path / "scores" / "scores.json").write_text(json.dumps(scores))
    write_report(ReportConfig(results=[str(tmp_path / n) for n in ("good", "bad", "other")],
                              scores=[str(tmp_path / "scores")], out=str(tmp_path / "rep")))
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "| Training data | smooth | grid | – |" in md
    assert "| Data quality: smoothness | **70.3** | 32.9 | – |" in md
    assert "| Data quality: error handling | **25.9** | 21.3 | – |" in md
