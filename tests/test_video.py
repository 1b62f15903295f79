"""Episode videos (issue 32): the rollout's frame hook, dpkit eval --videos, dpkit view,
and the report's <video> elements."""

import json
import shutil
import subprocess

import numpy as np
import pytest

from conftest import run_cli
from dpkit.eval.video import EpisodeVideos, VideoSpec, overlay, pick_frames, read_frames, write_mp4
from dpkit.policy.base import Policy


def test_mp4_has_every_frame_and_decodes(tmp_path):
    frames = [overlay(np.full((64, 64, 3), 40 * k, np.uint8), [f"frame {k}"], [("end", (255, 0, 0))])
              for k in range(5)]
    path = write_mp4(tmp_path / "v" / "a.mp4", frames, fps=10)
    back = read_frames(path)
    assert len(back) == 5 and back[0].shape == (64, 64, 3)
    assert abs(float(back[4].mean()) - float(frames[4].mean())) < 8        # lossy, but the same picture
    assert not list((tmp_path / "v").glob(".*part"))                        # renamed into place
    assert pick_frames(241, 1) == list(range(241)) and pick_frames(10, 4) == [0, 4, 8, 9]


class _Still(Policy):
    """Holds the EE where it starts: a policy without a network, every episode fails."""

    obs_keys = ("ee_pos",)

    def predict_chunk(self, obs_batch, steps=None, generators=None):
        ee = np.asarray(obs_batch["ee_pos"])[:, -1]
        return np.repeat(ee[:, None], self.horizon, axis=1).astype(np.float32)


def _run(tmp_path, of, n, episodes=3, max_steps=12, monkeypatch=None):
    from dpkit.envs.config import PushCubeConfig
    from dpkit.envs.push_cube import PushCubeEnv
    from dpkit.envs.scene import Cameras
    from dpkit.eval.rollout import run_group
    calls = []
    real = Cameras.video
    monkeypatch.setattr(Cameras, "video", lambda self, size=256: calls.append(size) or real(self, size))
    envs = [PushCubeEnv(PushCubeConfig(max_steps=max_steps)) for _ in range(episodes)]
    hook = EpisodeVideos(VideoSpec(dir=str(tmp_path / "videos"), n=n, of=of, size=64, label="still", steps=3))
    try:
        results = list(run_group(_Still(), envs, [(i, 100 + i) for i in range(episodes)], video=hook))
    finally:
        for e in envs:
            e.close()
    return hook, results, calls


def test_only_the_requested_episodes_are_rendered(tmp_path, monkeypatch):
    hook, results, calls = _run(tmp_path, "first", 1, monkeypatch=monkeypatch)
    files = sorted(p.name for p in (tmp_path / "videos").glob("*"))
    assert files == ["episode-0000.json", "episode-0000.mp4", "episode-0000.png"]
    assert len(results) == 3 and all(r["steps"] == 12 for r in results)
    frames = read_frames(tmp_path / "videos" / "episode-0000.mp4")
    assert len(frames) == 13 == hook.rendered == len(calls)          # reset + 12 steps; nobody else rendered
    facts = json.loads((tmp_path / "videos" / "episode-0000.json").read_text())
    assert facts["frames"] == 13 and facts["success"] is False and facts["render_s"] > 0
    assert frames[0].shape == (64, 64, 3)


def test_failure_videos_keep_the_first_failures(tmp_path, monkeypatch):
    hook, results, calls = _run(tmp_path, "failures", 2, monkeypatch=monkeypatch)
    assert not any(r["success"] for r in results)
    assert sorted(p.name for p in (tmp_path / "videos").glob("*.mp4")) == ["episode-0000.mp4", "episode-0001.mp4"]
    assert hook.rendered == len(calls) == 2 * 13                    # the third was logged, never rendered


@pytest.mark.slow
def test_eval_writes_videos_in_a_worker(tiny_policy, tmp_path, capsys):
    out = tmp_path / "ev"
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(out), "--episodes", "3", "--workers", "1",
                            "--group", "3", "--videos", "1", "--video_every", "8", "--video_size", "96",
                            "--names", "tiny", "--progress", "false", "--plots", "false"], capsys)
    assert code == 0, err
    rows = [json.loads(line) for line in (out / "tiny" / "episodes.jsonl").read_text().splitlines()]
    videos = sorted((out / "tiny" / "videos").glob("*.mp4"))
    assert [v.name for v in videos] == ["episode-0000.mp4"] and (out / "tiny" / "videos" / "episode-0000.png").is_file()
    steps = next(r["steps"] for r in rows if r["episode"] == 0)
    assert len(read_frames(videos[0])) == len(pick_frames(steps + 1, 8))
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / "bad"), "--videos_of", "worst"], capsys)
    assert code == 2 and "--videos_of" in err


def test_view_replays_a_recorded_episode(tmp_path, capsys):
    from dpkit.data.quality import score_store
    from dpkit.record.recorder import RecordConfig, record
    store = tmp_path / "demo.zarr"
    record(RecordConfig(out=str(store), episodes=2, workers=1, progress=False))
    worst = int(np.argmin([r["smoothness"] for r in score_store(str(store)).episodes]))
    out = tmp_path / "worst.mp4"
    code, stdout, err = run_cli(["view", str(store), "--worst_by", "smoothness", "--every", "4", "--size", "96",
                                 "--out", str(out)], capsys)
    assert code == 0, err
    assert f"episode {worst}:" in stdout and "smoothness" in stdout
    from dpkit.data.store import EpisodeStore
    length = int(EpisodeStore.open(store).lengths()[worst])
    frames = read_frames(out)
    assert frames[0].shape == (96, 96, 3) and out.with_suffix(".png").is_file()
    assert len(frames) in (len(pick_frames(length, 4)), len(pick_frames(length + 1, 4)))     # poses, or actions (+ the end)
    code, _, err = run_cli(["view", str(store), "--worst_by", "speed", "--out", str(out)], capsys)
    assert code == 2 and "--worst_by" in err


MAGENTA = (255, 0, 255)


def _eval_with_video(path, name="teacher", rate=0.8, latency=30.0):
    path.mkdir(parents=True)
    pol = {"name": name, "success_rate": rate, "ci95": [rate - 0.08, rate + 0.07], "episodes": 100,
           "successes": int(100 * rate), "steps": 10, "latency_ms": {"mean": latency, "median": latency,
                                                                       "p95": latency * 1.2}}
    (path / "summary.json").write_text(json.dumps({"format": "dpkit-eval", "policies": [pol]}))
    vids = path / name / "videos"
    frames = [np.full((64, 64, 3), MAGENTA, np.uint8)] * 4
    write_mp4(vids / "episode-0003.mp4", frames, fps=10)
    from PIL import Image
    Image.new("RGB", (64, 64), MAGENTA).save(vids / "episode-0003.png")
    (path / name / "episodes.jsonl").write_text(json.dumps({"episode": 3, "success": False}) + "\n")


def test_report_embeds_videos_with_posters_and_opens_with_a_summary(tmp_path):
    from dpkit.report.report import ReportConfig, write_report
    _eval_with_video(tmp_path / "a")
    _eval_with_video(tmp_path / "b", name="student", rate=0.7, latency=5.0)
    r = write_report(ReportConfig(results=[str(tmp_path / "a"), str(tmp_path / "b")], out=str(tmp_path / "rep")))
    page = (tmp_path / "rep" / "report.html").read_text()
    assert r["videos"] == 2
    assert "<video controls" in page and "poster='videos/teacher/episode-0003.png'" in page
    assert (tmp_path / "rep" / "videos" / "teacher" / "episode-0003.mp4").is_file()
    assert (tmp_path / "rep" / "videos" / "student" / "episode-0003.png").is_file()
    assert "episode 3: failure" in page
    first = page.index('<div id="summary">')
    assert first < page.index('<table id="results">') and first < page.index("<video")
    summary = page[first:page.index("</div>", first)]
    assert "teacher: success 80.0 %" in summary and "72.0–87.0" in summary and "30.0 ms per chunk" in summary
    assert "the intervals overlap" in summary and "the fastest is student, 5.0 ms" in summary
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.splitlines()[2].startswith("- **Best policy**: teacher") and "(videos/teacher/episode-0003.mp4)" in md
    inline = write_report(ReportConfig(results=[str(tmp_path / "a")], out=str(tmp_path / "one"),
                                       self_contained=True))
    page = (tmp_path / "one" / "report.html").read_text()
    assert inline["videos"] == 1 and not (tmp_path / "one" / "videos").exists()
    assert "src='data:video/mp4;base64," in page and "poster='data:image/png;base64," in page


@pytest.mark.skipif(shutil.which("chromium") is None, reason="chromium not installed (.ci/run installs it)")
def test_video_poster_shows_in_headless_chromium(tmp_path):
    from PIL import Image

    from dpkit.report.report import ReportConfig, write_report
    _eval_with_video(tmp_path / "a")
    write_report(ReportConfig(results=[str(tmp_path / "a")], out=str(tmp_path / "rep")))
    page = (tmp_path / "rep" / "report.html").resolve()
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--hide-scrollbars", f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(["chromium", *flags, "--dump-dom", page.as_uri()], capture_output=True, text=True,
                         timeout=60).stdout
    assert "<video" in dom and 'poster="videos/teacher/episode-0003.png"' in dom
    shot = tmp_path / "shot.png"
    subprocess.run(["chromium", *flags, f"--screenshot={shot}", "--window-size=1000,1400", page.as_uri()],
                   capture_output=True, timeout=60)
    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    magenta = (pixels[..., 0] > 200) & (pixels[..., 1] < 60) & (pixels[..., 2] > 200)
    assert magenta.sum() > 20_000          # the 256 x 256 poster (less its control bar) is on the page


def test_frame_strip_tiles_evenly_spaced_frames_first_to_last(tmp_path):
    """scripts/frame_strip.py, the README's rollout figure."""
    from PIL import Image

    from conftest import load_repo_script
    fs = load_repo_script("scripts/frame_strip.py")
    assert fs.pick(11, 6) == [0, 2, 4, 6, 8, 10] and fs.pick(3, 6) == [0, 1, 2]
    frames = [np.full((64, 64, 3), 20 * k, np.uint8) for k in range(11)]
    video = write_mp4(tmp_path / "ep.mp4", frames, fps=10)
    out = fs.main([str(video), "--out", str(tmp_path / "fig" / "strip.png"), "--frames", "6"])
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (64, 6 * 64 + 5 * 4, 3)                            # 4-pixel gaps
    tiles = [img[:, i * 68:i * 68 + 64].mean() for i in range(6)]
    assert np.allclose(tiles, [20 * k for k in (0, 2, 4, 6, 8, 10)], atol=6)
    half = fs.main([str(video), "--out", str(tmp_path / "half.png"), "--frames", "2", "--height", "32"])
    assert Image.open(half).size == (2 * 32 + 4, 32)
