"""Videos of episodes: ``dpkit eval --videos N`` (docs/evaluation.md).

An evaluation films the first N episodes of each policy (``--videos_of first``) or
its first N failures (``--videos_of failures``) into ``OUT/<policy>/videos/``:
``episode-XXXX.mp4`` (H.264 through PyAV, ``size`` x ``size`` pixels, from the
overview camera :meth:`dpkit.envs.scene.Cameras.video`) and ``episode-XXXX.png``, its
last frame, as the poster (and ``episode-XXXX.json``: frames, render and encoding
seconds). Each frame carries the step, the simulated time and the
denoising steps K of the chunk being executed; the last one says whether the episode
succeeded.

The rollout (:func:`dpkit.eval.rollout.run_group`) calls the hook :class:`EpisodeVideos`:
``wants(episode)`` at the start of a group, ``frame(slot, env, info, calls)`` after
every env step of a filmed episode, ``finish(slot, result)`` when it ends. During the
episode the hook only logs the arm's joint angles and the cube's pose (tens of
microseconds a step); the frames are rendered once the group's filmed episodes have
ended, from those poses, on a private pybullet client (:class:`Stage`, the episode's
scene with a low-poly arm), and only for the episodes kept. So an episode that is not
filmed runs exactly as fast as without videos, and a filmed one that is dropped (a
success with ``failures``) costs only its pose log. Rendering holds up the group it
happens in (lockstep), so the wall times in that group's records include it. With
``failures`` the failure is only known at the end, so every episode of a group is
logged while fewer than N failure videos exist; of a group's failures the lowest
episode indices are filmed, and after the evaluation the folder keeps the N lowest
(several workers can each film one before they see the other's).

``dpkit view STORE`` replays one recorded demonstration with these tools (:mod:`dpkit.eval.view`).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError

VIDEOS_OF = ("first", "failures")
FONT_SIZE = 11


@dataclass
class VideoSpec:
    """What one policy's worker films (picklable: it travels with each group's task)."""

    dir: str                     # OUT/<policy>/videos
    n: int                       # episodes to film
    of: str = "first"            # first | failures
    size: int = 256              # pixels, square, even (H.264 in yuv420p)
    every: int = 1               # a frame every ``every`` control steps (and always the last)
    fps: float = 20.0            # frames per second of the file (control_hz / every: real time)
    label: str = ""              # the policy's name, on every frame
    steps: int | None = None     # K shown while no call of the episode has said its own


def video_spec(cfg, entry, env_cfg) -> VideoSpec | None:
    """The :class:`VideoSpec` of one evaluated policy (``cfg``: an EvalConfig), or None
    without ``--videos``."""
    if not getattr(cfg, "videos", 0):
        return None
    from dpkit.envs.config import PushCubeConfig
    if not isinstance(env_cfg, PushCubeConfig):
        raise DpkitError("--videos films the push-cube task only, not a gymnasium env")
    every = max(1, int(getattr(cfg, "video_every", 1)))
    return VideoSpec(dir=str(Path(cfg.out) / entry.name / "videos"), n=int(cfg.videos), of=cfg.videos_of,
                     size=int(getattr(cfg, "video_size", 256)), every=every,
                     fps=float(env_cfg.control_hz) / every, label=entry.name,
                     steps=entry.steps or (entry.meta.get("policy_config") or {}).get("diffusion", {}).get(
                         "inference_steps"))


def check_options(videos: int, of: str, size: int = 256, every: int = 1) -> None:
    """One-line errors for bad video options (EvalConfig.validate calls it)."""
    if videos < 0:
        raise DpkitError(f"--videos must be 0 (off) or a number of episodes, got {videos}")
    if of not in VIDEOS_OF:
        raise DpkitError(f"--videos_of must be one of {', '.join(VIDEOS_OF)}, got '{of}'")
    if size < 32 or size % 2:
        raise DpkitError(f"--video_size must be even and at least 32, got {size}")
    if every < 1:
        raise DpkitError(f"--video_every must be at least 1, got {every}")


# ---------------------------------------------------------------- poses, frames, files
def capture(env) -> tuple:
    """The arm's joint angles (fingers included) and the cube's pose: all a frame shows
    that moves."""
    from dpkit.envs.robot import ARM_JOINTS, FINGER_JOINTS
    c = env.c
    q = tuple(s[0] for s in c.getJointStates(env.robot.uid, ARM_JOINTS + FINGER_JOINTS))
    pos, orn = c.getBasePositionAndOrientation(env.bodies["cube"])
    return q, tuple(pos), tuple(orn)


LOW_POLY = True      # render the arm with its collision meshes (3.5k triangles, not 100k): about half the time


def _low_poly_urdf() -> str:
    """The Panda's URDF with its collision meshes as visuals, written once per machine
    (absolute mesh paths, so it can live in the temp folder)."""
    import hashlib
    import re
    import tempfile

    from dpkit.envs._bullet import pybullet_data
    from dpkit.envs.robot import URDF
    root = Path(pybullet_data.getDataPath()) / URDF
    text = re.sub(r"<visual>.*?</visual>", lambda m: m.group(0).replace("meshes/visual/", "meshes/collision/"),
                  root.read_text(), flags=re.S)
    text = text.replace("package://meshes/", f"{root.parent}/meshes/")
    path = Path(tempfile.gettempdir()) / f"dpkit-panda-video-{hashlib.sha1(text.encode()).hexdigest()[:10]}.urdf"
    if not path.is_file():
        tmp = path.with_name(f"{path.name}.{os.getpid()}.part")
        tmp.write_text(text)
        os.replace(tmp, path)
    return str(path)


class Stage:
    """A private DIRECT client where video frames are rendered: the episode's scene
    (``build_scene`` with its config: colours, cube size, light, distractor) and the arm,
    posed from logged states (:func:`capture`) without physics. Rendering here rather than
    in the env leaves the env alone, and the low-poly arm (``LOW_POLY``) halves the
    TinyRenderer's time per frame."""

    def __init__(self):
        from dpkit.envs._bullet import connect
        self.c = connect()
        self.cfg = None

    def build(self, cfg) -> None:
        from dpkit.envs.robot import URDF
        from dpkit.envs.scene import Cameras, build_scene
        c = self.c
        c.resetSimulation()
        self.bodies = build_scene(c, cfg)
        self.arm = c.loadURDF(_low_poly_urdf() if LOW_POLY else URDF, [0, 0, 0], useFixedBase=True)
        self.cameras = Cameras(c, cfg, self.bodies, self.arm)
        self.cfg = cfg

    def render(self, state: tuple, size: int) -> np.ndarray:
        """The overview camera's picture (:meth:`dpkit.envs.scene.Cameras.video`) of ``state``."""
        from dpkit.envs.robot import ARM_JOINTS, FINGER_JOINTS
        q, pos, orn = state
        c = self.c
        for j, qj in zip(ARM_JOINTS + FINGER_JOINTS, q):
            c.resetJointState(self.arm, j, float(qj), 0.0)
        c.resetBasePositionAndOrientation(self.bodies["cube"], list(pos), list(orn))
        return self.cameras.video(size)

    def close(self) -> None:
        from dpkit.envs._bullet import p
        try:
            self.c.disconnect()
        except p.error:
            pass


_FONT = None


def _font():
    global _FONT
    if _FONT is None:
        from PIL import ImageFont
        try:
            _FONT = ImageFont.load_default(size=FONT_SIZE)      # Pillow >= 10.1 with FreeType
        except (TypeError, OSError, ImportError):
            _FONT = ImageFont.load_default()                     # the built-in bitmap font
    return _FONT


def overlay(rgb: np.ndarray, top: list, bottom: list = ()) -> np.ndarray:
    """``rgb`` with the ``top`` lines on a darkened band at the top and the ``bottom``
    ones on a band at the bottom; a line is a text or (text, RGB colour), white by
    default (PIL, which matplotlib brings). A browser's controls cover the bottom band of
    a paused video, so what its poster must show goes on top."""
    from PIL import Image, ImageDraw
    img = np.array(rgb, dtype=np.uint8, copy=True)
    top = [(x, (255, 255, 255)) if isinstance(x, str) else x for x in top]
    bottom = [(x, (255, 255, 255)) if isinstance(x, str) else x for x in bottom]
    step = FONT_SIZE + 3
    if top:
        band = img[:step * len(top) + 4]
        band[:] = (band * 0.45).astype(np.uint8)
    if bottom:
        band = img[-(step * len(bottom) + 6):]
        band[:] = (band * 0.35).astype(np.uint8)
    pic = Image.fromarray(img)
    draw = ImageDraw.Draw(pic)
    font = _font()
    for k, (text, color) in enumerate(top):
        draw.text((4, 2 + k * step), text, fill=tuple(color), font=font)
    for k, (text, color) in enumerate(bottom):
        draw.text((4, img.shape[0] - step * (len(bottom) - k) - 3), text, fill=tuple(color), font=font)
    return np.asarray(pic)


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """H.264 (yuv420p, web-playable, ``+faststart``) of RGB ``frames``; written to a
    hidden part file and renamed, so a file named ``*.mp4`` is always complete."""
    import av
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.part")
    h, w = frames[0].shape[:2]
    container = av.open(str(tmp), mode="w", format="mp4", options={"movflags": "+faststart"})
    try:
        stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.width, stream.height, stream.pix_fmt = w, h, "yuv420p"
        stream.options = {"crf": "23", "preset": "veryfast", "threads": "1"}
        for f in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(np.ascontiguousarray(f), format="rgb24")))
        container.mux(stream.encode(None))
    finally:
        container.close()
    os.replace(tmp, path)
    return path


def write_poster(path: str | Path, frame: np.ndarray) -> Path:
    from PIL import Image
    Image.fromarray(frame).save(path)
    return Path(path)


def read_frames(path: str | Path) -> list[np.ndarray]:
    """Decode a video back to RGB frames (tests, checks)."""
    import av
    with av.open(str(path)) as container:
        return [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]


def videos_in(folder: str | Path) -> list[Path]:
    """The finished episode videos of a folder, by episode."""
    folder = Path(folder)
    return sorted(folder.glob("episode-*.mp4")) if folder.is_dir() else []


def prune(folder: str | Path, n: int) -> list[Path]:
    """Keep the ``n`` lowest-numbered videos (posters, facts) of ``folder``; return the kept."""
    files = videos_in(folder)
    for f in files[n:]:
        for suffix in (".mp4", ".png", ".json"):
            f.with_suffix(suffix).unlink(missing_ok=True)
    return files[:n]


def pick_frames(n_states: int, every: int) -> list[int]:
    """Indices of the logged states that become frames: every ``every``-th, and the last."""
    idx = list(range(0, n_states, every))
    if idx[-1] != n_states - 1:
        idx.append(n_states - 1)
    return idx


# ---------------------------------------------------------------- the rollout's hook
@dataclass
class _Film:
    env: object
    cfg: object                                     # the episode's env config (a varied one's own)
    states: list = field(default_factory=list)      # (capture(env), step, sim_time, K)
    result: dict | None = None


class EpisodeVideos:
    """The frame hook of :func:`dpkit.eval.rollout.run_group` (module docstring)."""

    def __init__(self, spec: VideoSpec):
        self.spec = spec
        self.dir = Path(spec.dir)
        self._open: dict[int, _Film] = {}
        self._ended: list[_Film] = []
        self.rendered = 0                       # frames rendered so far (tests count them)
        self.written: list[Path] = []
        self._stage: Stage | None = None

    def wants(self, episode: int) -> bool:
        """Whether to log ``episode`` (asked when its group starts)."""
        if self.spec.of == "first":
            return episode < self.spec.n
        return len(videos_in(self.dir)) < self.spec.n

    def frame(self, slot: int, env, info: dict | None = None, calls: list | None = None) -> None:
        """After a reset (``info`` None) or an env step of the episode in ``slot``."""
        if info is None:
            film = self._open[slot] = _Film(env, env.cfg)
            step, sim_time = 0, 0.0
        else:
            film = self._open[slot]
            step, sim_time = int(info["steps"]), float(info["sim_time"])
        k = (calls[-1].get("steps") if calls else None) or self.spec.steps
        film.states.append((capture(env), step, sim_time, k))

    def finish(self, slot: int, result: dict) -> None:
        """The episode in ``slot`` ended; once every logged episode of the group has,
        the kept ones are rendered and written."""
        film = self._open.pop(slot, None)
        if film is None:
            return
        film.result = result
        if result["sim_time"] > film.states[-1][2] + 1e-9:     # ended while the robot held (env.advance)
            film.states.append((capture(film.env), result["steps"], result["sim_time"], film.states[-1][3]))
        self._ended.append(film)
        if not self._open:
            ended, self._ended = sorted(self._ended, key=lambda f: f.result["episode"]), []
            for f in ended:
                if self.spec.of == "failures" and (f.result["success"] or len(videos_in(self.dir)) >= self.spec.n):
                    continue
                self.written.append(self._write(f))
            if self._stage is not None:
                self._stage.close()
                self._stage = None

    def _write(self, film: _Film) -> Path:
        spec, res = self.spec, film.result
        max_steps = film.cfg.max_steps
        t0 = time.perf_counter()
        if self._stage is None:
            self._stage = Stage()
        self._stage.build(film.cfg)
        frames = []
        picks = pick_frames(len(film.states), spec.every)
        for n, i in enumerate(picks):
            state, step, sim_time, k = film.states[i]
            top = [f"{spec.label}  episode {res['episode']}"[:44],
                   f"step {step}/{max_steps}  t {sim_time:.2f} s  K {k if k else '-'}"]
            if n == len(picks) - 1:
                top.append((f"SUCCESS at step {res['steps']}", (90, 230, 90)) if res["success"] else
                           (f"FAILED: cube {100 * res['final_dist']:.1f} cm from target", (255, 90, 90)))
            frames.append(overlay(self._stage.render(state, spec.size), top))
        self.rendered += len(frames)
        t1 = time.perf_counter()
        path = write_mp4(self.dir / f"episode-{res['episode']:04d}.mp4", frames, spec.fps)
        write_poster(path.with_suffix(".png"), frames[-1])
        # What the video cost (the benchmark and docs read it): render (scene + frames + overlay), encode.
        facts = {"episode": res["episode"], "success": res["success"], "frames": len(frames), "fps": spec.fps,
                 "size": spec.size, "render_s": round(t1 - t0, 3), "encode_s": round(time.perf_counter() - t1, 3)}
        path.with_suffix(".json").write_text(json.dumps(facts) + "\n")
        return path


def make_hook(spec: VideoSpec | None) -> EpisodeVideos | None:
    return EpisodeVideos(spec) if spec is not None else None
