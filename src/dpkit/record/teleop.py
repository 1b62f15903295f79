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
from dpkit.record.session import STRATEGIES, log_session, open_or_create, record_step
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


def _key_triggered(client, keys) -> set[str]:
    from dpkit.envs._bullet import p
    events = client.getKeyboardEvents()
    return {k for k in keys if events.get(ord(k), 0) & p.KEY_WAS_TRIGGERED}


class SliderSource:
    """Debug sliders for EE x/y; keys r (reset) and q (quit)."""

    def __init__(self, client, cfg):
        self.client = client
        self.cfg = cfg
        self._ids = None

    def on_reset(self, ee_xy) -> None:
        # resetSimulation removes debug items: make the sliders anew, at the EE.
        c, cfg = self.client, self.cfg
        self._ids = (c.addUserDebugParameter("EE x", cfg.workspace_x[0], cfg.workspace_x[1], float(ee_xy[0])),
                     c.addUserDebugParameter("EE y", cfg.workspace_y[0], cfg.workspace_y[1], float(ee_xy[1])))

    def poll(self) -> TeleopEvent:
        keys = _key_triggered(self.client, "rq")
        x = self.client.readUserDebugParameter(self._ids[0])
        y = self.client.readUserDebugParameter(self._ids[1])
        return TeleopEvent(target=np.array([x, y]), reset="r" in keys, quit="q" in keys)


class MouseSource:
    """The EE follows the mouse pointer on the table; keys r (reset) and q (quit)."""

    def __init__(self, client, cfg):
        self.client = client
        self.cfg = cfg

    def on_reset(self, ee_xy) -> None:
        from dpkit.envs._bullet import p
        self.client.configureDebugVisualizer(p.COV_ENABLE_MOUSE_PICKING, 0)

    def poll(self) -> TeleopEvent:
        keys = _key_triggered(self.client, "rq")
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


class TeleopSession:
    """Turns input events into recorded episodes."""

    def __init__(self, env, source, store, seeds, keep_failed: bool = False, realtime: bool = False):
        self.env = env
        self.source = source
        self.store = store
        self.seeds = iter(seeds)
        self.keep_failed = keep_failed
        self.realtime = realtime
        self._teleop_code = STRATEGIES.index("teleop")
        self.attempts = self.successes = self.kept = 0

    def _finish(self, steps: dict, seed: int, success: bool) -> None:
        self.attempts += 1
        self.successes += int(success)
        if steps and (success or self.keep_failed):
            arrays = {k: np.stack(v) for k, v in steps.items()}
            self.store.append_episode(arrays, {"seed": seed, "success": int(success),
                                               "steps": len(steps["action"]), "strategy": self._teleop_code,
                                               "nudge": 0, "overshoot": 0})
            self.kept += 1

    def run(self, max_episodes: int) -> dict:
        env = self.env
        while self.kept < max_episodes:
            seed = next(self.seeds)
            obs, _ = env.reset(seed=seed)
            self.source.on_reset(obs["ee_pos"])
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
    start = int(store.attrs.get("attempts", 0))
    seeds = (episode_seed(cfg.seed, start + i) for i in range(10**9))
    print(f"{cfg.expert}: drive the EE; r = end episode and reset, q = quit", flush=True)
    session = TeleopSession(env, source, store, seeds, keep_failed=cfg.keep_failed, realtime=True)
    try:
        summary = session.run(cfg.episodes)
    finally:
        log_session(store, cfg, start, session.attempts,
                    {"expert": cfg.expert, "seed": cfg.seed, "first_attempt": start,
                     "attempts": session.attempts, "successes": session.successes,
                     "kept": session.kept, "strategies": {"teleop": session.attempts}})
        env.close()
    return summary
