"""Human teleoperation in the PyBullet GUI (docs/foundation.md, "Teleoperation").

Two input sources drive the EE target on the table plane:

* ``SliderSource``: two debug sliders for EE x and y (the seed's dataset 1);
* ``MouseSource``: the EE follows the mouse pointer, projected onto the table
  (the seed's mouse controller of dataset 3).

In both, key ``r`` ends the episode and resets the scene, ``q`` ends the session.
A :class:`TeleopSession` turns the events into episodes; it knows nothing about
screens, so tests feed it scripted events (see ``ScriptedSource``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dpkit.config import DpkitError
from dpkit.record.session import STRATEGIES, log_session, next_attempt, open_or_create, record_step
from dpkit.seeding import episode_seed


@dataclass
class TeleopEvent:
    target: np.ndarray | None = None   # new EE target (x, y), or None to keep the last
    reset: bool = False                # end this episode and start a new one
    quit: bool = False                 # end the session


def screen_to_table(px: float, py: float, width: int, height: int, view, proj, z: float) -> np.ndarray | None:
    """Table point (x, y) under screen pixel (px, py) on the plane at height z.

    ``view`` and ``proj`` are pybullet's column-major 4x4 matrices (flat, 16 values).
    Returns None when the ray does not hit the plane in front of the camera.
    """
    V = np.asarray(view, dtype=np.float64).reshape(4, 4).T
    P = np.asarray(proj, dtype=np.float64).reshape(4, 4).T
    inv = np.linalg.inv(P @ V)
    ndc = np.array([2.0 * px / width - 1.0, 1.0 - 2.0 * py / height])
    near = inv @ np.array([ndc[0], ndc[1], -1.0, 1.0])
    far = inv @ np.array([ndc[0], ndc[1], 1.0, 1.0])
    near, far = near[:3] / near[3], far[:3] / far[3]
    direction = far - near
    if abs(direction[2]) < 1e-12:
        return None
    t = (z - near[2]) / direction[2]
    if t < 0:
        return None
    return (near + t * direction)[:2]


def _key_triggered(client, keys, down: set[str]) -> set[str]:
    """The keys pressed since the last poll. pybullet keeps one state per key, so a tap
    shorter than a poll can come as a bare KEY_WAS_RELEASED (seen under Xvfb, and a slow
    GUI polls seldom): that is a press too, unless the key was seen down before. ``down``
    holds the keys seen down; the caller keeps it from poll to poll."""
    from dpkit.envs._bullet import p
    events = client.getKeyboardEvents()
    pressed = set()
    for k in keys:
        state = events.get(ord(k), 0)
        if state & p.KEY_WAS_TRIGGERED or (state & p.KEY_WAS_RELEASED and k not in down):
            pressed.add(k)
        if state & p.KEY_IS_DOWN:
            down.add(k)
        elif state & p.KEY_WAS_RELEASED:
            down.discard(k)
    return pressed


class SliderSource:
    """Debug sliders for EE x/y; keys r (reset) and q (quit)."""

    def __init__(self, client, cfg):
        self.client = client
        self.cfg = cfg
        self._ids = None
        self._down: set[str] = set()

    def on_reset(self, ee_xy) -> None:
        # resetSimulation removes debug items: make the sliders anew, at the EE.
        c, cfg = self.client, self.cfg
        self._ids = (c.addUserDebugParameter("EE x", cfg.workspace_x[0], cfg.workspace_x[1], float(ee_xy[0])),
                     c.addUserDebugParameter("EE y", cfg.workspace_y[0], cfg.workspace_y[1], float(ee_xy[1])))

    def poll(self) -> TeleopEvent:
        keys = _key_triggered(self.client, "rq", self._down)
        x = self.client.readUserDebugParameter(self._ids[0])
        y = self.client.readUserDebugParameter(self._ids[1])
        return TeleopEvent(target=np.array([x, y]), reset="r" in keys, quit="q" in keys)


class MouseSource:
    """The EE follows the mouse pointer on the table; keys r (reset) and q (quit)."""

    def __init__(self, client, cfg):
        self.client = client
        self.cfg = cfg
        self._down: set[str] = set()

    def on_reset(self, ee_xy) -> None:
        from dpkit.envs._bullet import p
        self.client.configureDebugVisualizer(p.COV_ENABLE_MOUSE_PICKING, 0)

    def poll(self) -> TeleopEvent:
        keys = _key_triggered(self.client, "rq", self._down)
        target = None
        moves = [e for e in self.client.getMouseEvents() if e[0] == 1]   # MOUSE_MOVE_EVENT
        if moves:
            _, px, py = moves[-1][:3]
            cam = self.client.getDebugVisualizerCamera()
            target = screen_to_table(px, py, cam[0], cam[1], cam[2], cam[3], self.cfg.ee_height)
        return TeleopEvent(target=target, reset="r" in keys, quit="q" in keys)


class ScriptedSource:
    """Replays a list of events (one per control step): teleop without a screen."""

    def __init__(self, events: list[TeleopEvent]):
        self.events = list(events)

    def on_reset(self, ee_xy) -> None:
        pass

    def poll(self) -> TeleopEvent:
        return self.events.pop(0) if self.events else TeleopEvent(quit=True)


# The GUI camera on the workspace, seen from beyond the target (+x) and above, so the arm
# stands at the far side and hides neither the start region nor the target; screen right is +y.
# pybullet's default sits 5 m away, where robot and cube are a few pixels.
WINDOW_CAMERA = {"cameraDistance": 1.0, "cameraYaw": 90.0, "cameraPitch": -50.0,
                 "cameraTargetPosition": [0.36, 0.0, 0.12]}
START_COLOR, TARGET_COLOR, TEXT_COLOR = (0.1, 0.3, 0.9), (0.0, 0.55, 0.0), (0.05, 0.05, 0.05)


class TeleopWindow:
    """The PyBullet GUI window a demonstrator works in: the camera on the workspace, no
    "Synthetic Camera" preview panes, the start region's rectangle and a ring around the target
    drawn on the table, and the keys and the episode count written beside them.

    ``sliders``: keep the GUI side panel, where the slider source's "EE x"/"EE y" live;
    without it (the mouse source) the panel is turned off and the scene fills the window.
    """

    def __init__(self, client, cfg, goal: int, sliders: bool):
        self.client = client
        self.cfg = cfg
        self.goal = goal
        self.sliders = sliders

    def setup(self) -> None:
        """Once, after the GUI opened: camera and panels (they outlive resetSimulation)."""
        from dpkit.envs._bullet import p
        c = self.client
        for flag in (p.COV_ENABLE_RGB_BUFFER_PREVIEW, p.COV_ENABLE_DEPTH_BUFFER_PREVIEW,
                     p.COV_ENABLE_SEGMENTATION_MARK_PREVIEW):
            c.configureDebugVisualizer(flag, 0)
        c.configureDebugVisualizer(p.COV_ENABLE_GUI, int(self.sliders))
        c.resetDebugVisualizerCamera(**WINDOW_CAMERA)

    def pause(self) -> None:
        """No GUI frames until :meth:`draw` is done: with rendering on, every pybullet call
        (the reset's URDF loads, each debug line) waits for a frame; measured under Xvfb,
        reset and drawing took 7.6 s and 7.9 s rendering, 1.6 s and 0.3 s paused."""
        from dpkit.envs._bullet import p
        self.client.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 0)

    def draw(self, kept: int, attempts: int) -> None:
        """After every reset: resetSimulation removes debug lines and texts, so all anew.
        Then rendering resumes (see :meth:`pause`)."""
        from dpkit.envs._bullet import p
        c, cfg = self.client, self.cfg
        self.pause()
        z = 0.002
        (x0, x1), (y0, y1) = cfg.start_x, cfg.start_y
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        for a, b in zip(corners, corners[1:] + corners[:1]):
            c.addUserDebugLine([a[0], a[1], z], [b[0], b[1], z], START_COLOR, lineWidth=2.0)
        tx, ty = cfg.target
        r = 2.5 * cfg.success_radius      # a ring around the marker disc (which is the success radius)
        angles = np.linspace(0.0, 2 * np.pi, 33)
        ring = [(tx + r * np.cos(t), ty + r * np.sin(t)) for t in angles]
        for a, b in zip(ring, ring[1:]):
            c.addUserDebugLine([a[0], a[1], z], [b[0], b[1], z], TARGET_COLOR, lineWidth=2.0)
        c.addUserDebugText("start region", [x0, y1 + 0.03, z], START_COLOR, textSize=1.2)
        c.addUserDebugText("target", [tx, ty + 1.3 * r, z], TARGET_COLOR, textSize=1.2)
        c.addUserDebugText("r = reset episode   q = quit", self._legend(0), TEXT_COLOR, textSize=1.3)
        # The counts change only when an episode ends, and a reset (this redraw) follows.
        c.addUserDebugText(f"episodes kept {kept}/{self.goal}, attempts {attempts}", self._legend(1),
                           TEXT_COLOR, textSize=1.3)
        c.configureDebugVisualizer(p.COV_ENABLE_RENDERING, 1)

    def _legend(self, line: int) -> list[float]:
        """Where legend line ``line`` starts: on the table between the target and the camera,
        near the middle of the screen (the slider mode's side panels cover its edges)."""
        tx, ty = self.cfg.target
        return [tx + 0.10 + 0.05 * line, ty - 0.15, 0.002]


class TeleopSession:
    """Turns input events into recorded episodes.

    ``window`` (a :class:`TeleopWindow`, optional) is redrawn after every reset; the
    session itself knows nothing about screens.
    """

    def __init__(self, env, source, store, seeds, keep_failed: bool = False, realtime: bool = False,
                 first_attempt: int = 0, window=None):
        self.env = env
        self.source = source
        self.window = window
        self.store = store
        self.seeds = iter(seeds)
        self.keep_failed = keep_failed
        self.realtime = realtime
        self._teleop_code = STRATEGIES.index("teleop")
        self.first_attempt = first_attempt     # the attempt index of the first seed (``meta/attempt``)
        self.attempts = self.successes = self.kept = 0

    def _finish(self, steps: dict, seed: int, success: bool) -> None:
        attempt = self.first_attempt + self.attempts     # one seed per attempt, as the scripted recorder
        self.attempts += 1
        self.successes += int(success)
        if steps and (success or self.keep_failed):
            arrays = {k: np.stack(v) for k, v in steps.items()}
            self.store.append_episode(arrays, {"seed": seed, "attempt": int(attempt), "success": int(success),
                                               "steps": len(steps["action"]), "strategy": self._teleop_code,
                                               "nudge": 0, "overshoot": 0})
            self.kept += 1

    def run(self, max_episodes: int) -> dict:
        env = self.env
        while self.kept < max_episodes:
            seed = next(self.seeds)
            if self.window is not None:
                self.window.pause()
            obs, _ = env.reset(seed=seed)
            self.source.on_reset(obs["ee_pos"])
            if self.window is not None:
                self.window.draw(self.kept, self.attempts)     # and rendering resumes
            target = np.asarray(obs["ee_pos"], dtype=np.float64)
            steps: dict[str, list] = {}
            while True:
                tick = time.perf_counter()
                event = self.source.poll()
                if event.quit:
                    if steps:
                        self._finish(steps, seed, False)
                    return self.summary()
                if event.reset:
                    self._finish(steps, seed, False)
                    break
                if event.target is not None:
                    target = np.asarray(event.target, dtype=np.float64)
                obs, _, terminated, truncated, info = record_step(env, obs, target, steps)
                if terminated or truncated:
                    self._finish(steps, seed, bool(info["is_success"]))
                    break
                if self.realtime:
                    time.sleep(max(0.0, env.cfg.dt - (time.perf_counter() - tick)))
        return self.summary()

    def summary(self) -> dict:
        return {"teleop": True, "attempts": self.attempts, "successes": self.successes, "kept": self.kept,
                "episodes_in_store": self.store.n_episodes}


def record_teleop(cfg) -> dict:
    """``dpkit record --expert teleop-sliders|teleop-mouse``: opens the PyBullet GUI."""
    import os

    from dpkit.envs.push_cube import PushCubeEnv

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise DpkitError("teleop needs a screen (no DISPLAY); scripted experts run without one")
    store = open_or_create(cfg.out, cfg.env)
    env = PushCubeEnv(cfg.env, gui=True)
    source_cls = SliderSource if cfg.expert == "teleop-sliders" else MouseSource
    source = source_cls(env.c, cfg.env)
    window = TeleopWindow(env.c, cfg.env, goal=cfg.episodes, sliders=cfg.expert == "teleop-sliders")
    window.setup()
    start = next_attempt(store)      # after the store's last attempt, also after a kill -9
    seeds = (episode_seed(cfg.seed, start + i) for i in range(10**9))
    print(f"{cfg.expert}: drive the EE; r = end episode and reset, q = quit", flush=True)
    session = TeleopSession(env, source, store, seeds, keep_failed=cfg.keep_failed, realtime=True,
                            first_attempt=start, window=window)
    try:
        summary = session.run(cfg.episodes)
    finally:
        log_session(store, cfg, start, session.attempts,
                    {"expert": cfg.expert, "seed": cfg.seed, "first_attempt": start,
                     "attempts": session.attempts, "successes": session.successes,
                     "kept": session.kept, "strategies": {"teleop": session.attempts}})
        env.close()
        store.close()                # release the store's write lock
    return summary
