import numpy as np

from dpkit.data.store import EpisodeStore
from dpkit.envs._bullet import p
from dpkit.envs.config import PushCubeConfig
from dpkit.record.smooth import SmoothExpert
from dpkit.record.teleop import (MouseSource, ScriptedSource, SliderSource, TeleopEvent, TeleopSession,
                                 screen_to_table)


class ExpertHand:
    """A 'person' at the controls: targets from the smooth expert, an r press after a few
    steps of the first episode (which must then be dropped)."""

    def __init__(self, env, press_r_at=5):
        self.env = env
        self.press_r_at = press_r_at
        self.episode = -1
        self.t = 0

    def on_reset(self, ee_xy):
        self.episode += 1
        self.t = 0
        self.expert = SmoothExpert(self.env.cfg, np.random.default_rng(self.episode))
        self.expert.reset(self.env._observe())

    def poll(self):
        self.t += 1
        if self.episode == 0 and self.t == self.press_r_at:
            return TeleopEvent(reset=True)
        return TeleopEvent(target=self.expert.act(self.env._observe()))


def test_session_records_successes_and_r_resets(env, tmp_path):
    store = EpisodeStore.create(tmp_path / "t.zarr", {"env_config": {}})
    session = TeleopSession(env, ExpertHand(env), store, seeds=range(100, 200))
    summary = session.run(max_episodes=2)
    assert summary["kept"] == 2 and summary["attempts"] >= 3      # the r-reset episode is not kept
    assert store.n_episodes == 2
    assert list(store.meta("seed")) == [101, 102]


def test_quit_event_ends_session(env, tmp_path):
    store = EpisodeStore.create(tmp_path / "q.zarr", {"env_config": {}})
    events = [TeleopEvent(target=np.array([0.25, 0.1]))] * 3 + [TeleopEvent(quit=True)]
    summary = TeleopSession(env, ScriptedSource(events), store, seeds=range(5)).run(max_episodes=5)
    assert summary["kept"] == 0 and store.n_episodes == 0


def test_screen_to_table_inverts_the_camera():
    view = p.computeViewMatrix([1.0, 0.2, 0.8], [0.45, 0.0, 0.0], [0, 0, 1])
    proj = p.computeProjectionMatrixFOV(60, 4 / 3, 0.01, 5)
    world = np.array([0.5, -0.1, 0.025, 1.0])
    V = np.asarray(view).reshape(4, 4).T
    P = np.asarray(proj).reshape(4, 4).T
    clip = P @ V @ world
    ndc = clip[:3] / clip[3]
    w, h = 640, 480
    px, py = (ndc[0] + 1) / 2 * w, (1 - ndc[1]) / 2 * h
    xy = screen_to_table(px, py, w, h, view, proj, 0.025)
    assert np.allclose(xy, world[:2], atol=1e-6)


class FakeGUI:
    """Stands in for a GUI client: sliders, keyboard and mouse from a script."""

    def __init__(self):
        self.params = {}
        self.keys = {}
        self.mouse = []

    def addUserDebugParameter(self, name, lo, hi, start):
        self.params[len(self.params)] = start
        return len(self.params) - 1

    def readUserDebugParameter(self, i):
        return self.params[i]

    def getKeyboardEvents(self):
        keys, self.keys = self.keys, {}
        return keys

    def getMouseEvents(self):
        ev, self.mouse = self.mouse, []
        return ev

    def configureDebugVisualizer(self, *a):
        pass

    def getDebugVisualizerCamera(self):
        view = p.computeViewMatrix([0.45, 0.0, 1.5], [0.45, 0.0, 0.0], [1, 0, 0])
        proj = p.computeProjectionMatrixFOV(60, 1.0, 0.01, 5)
        return (400, 400, view, proj)


def test_slider_and_mouse_sources_read_their_inputs():
    gui, cfg = FakeGUI(), PushCubeConfig()
    sliders = SliderSource(gui, cfg)
    sliders.on_reset(np.array([0.2, 0.0]))
    gui.params[0], gui.params[1] = 0.33, -0.12
    ev = sliders.poll()
    assert np.allclose(ev.target, [0.33, -0.12]) and not ev.reset
    gui.keys = {ord("r"): p.KEY_WAS_TRIGGERED}
    assert sliders.poll().reset
    mouse = MouseSource(gui, cfg)
    mouse.on_reset(np.zeros(2))
    gui.mouse = [(1, 200, 200, -1, 0)]            # pointer at the screen centre
    ev = mouse.poll()
    assert np.allclose(ev.target, [0.45, 0.0], atol=1e-3)
    assert mouse.poll().target is None            # no movement: keep the last target
    gui.keys = {ord("q"): p.KEY_WAS_TRIGGERED}
    assert mouse.poll().quit


def test_teleop_does_not_import_the_recorder():
    # recorder imports teleop; the shared pieces live in dpkit.record.session.
    import subprocess
    import sys
    code = "import sys, dpkit.record.teleop; sys.exit('dpkit.record.recorder' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
