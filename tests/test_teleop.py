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


def test_teleop_episodes_carry_their_attempt_and_resume_after_it(tmp_path, monkeypatch):
    """``dpkit record --expert teleop-*`` writes ``meta/attempt`` as the scripted recorder
    does (one seed per attempt, r-resets counted), and a later session, scripted or
    teleop, starts after the largest attempt even when the count was never saved."""
    import dpkit.envs.push_cube as push_cube
    import dpkit.record.teleop as teleop
    from dpkit.record.recorder import RecordConfig, record
    from dpkit.record.session import next_attempt
    from dpkit.seeding import episode_seed

    envs, real_env = [], push_cube.PushCubeEnv

    def headless(cfg, gui=False):                  # the GUI env, without a window
        envs.append(real_env(cfg))
        return envs[-1]
    monkeypatch.setenv("DISPLAY", ":fake")
    monkeypatch.setattr(push_cube, "PushCubeEnv", headless)
    monkeypatch.setattr(teleop, "SliderSource", lambda client, cfg: ExpertHand(envs[-1]))   # a 'person'
    monkeypatch.setattr(teleop.time, "sleep", lambda s: None)

    out = tmp_path / "t.zarr"
    summary = record(RecordConfig(out=str(out), expert="teleop-sliders", episodes=2, progress=False))
    assert summary["kept"] == 2 and summary["attempts"] == 3          # attempt 0 ended by r
    store = EpisodeStore.open(out)
    assert list(store.meta("attempt")) == [1, 2]
    assert list(store.meta("seed")) == [episode_seed(0, 1), episode_seed(0, 2)]
    assert next_attempt(store) == 3
    # A session killed before it counted its attempts: the attempt meta still moves the start on.
    store = EpisodeStore.open(out, mode="a")
    store.update_attrs(attempts=0)
    assert next_attempt(store) == 3
    store.close()
    record(RecordConfig(out=str(out), expert="teleop-sliders", episodes=1, progress=False))
    store = EpisodeStore.open(out)
    assert list(store.meta("attempt")) == [1, 2, 4]                   # 3 was the new session's r-reset
    assert len(set(store.meta("seed").tolist())) == 3



class CallLog:
    """Stands in for the GUI client of :class:`TeleopWindow`: records its calls."""

    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.calls.append((name, args, kwargs))
            return len(self.calls)
        return call

    def named(self, name):
        return [(a, k) for n, a, k in self.calls if n == name]


def _on_screen(camera, points):
    """NDC (x, y) of world points in pybullet's GUI camera (fov 90, aspect 4:3, read under Xvfb)."""
    view = p.computeViewMatrixFromYawPitchRoll(camera["cameraTargetPosition"], camera["cameraDistance"],
                                               camera["cameraYaw"], camera["cameraPitch"], 0, 2)
    proj = p.computeProjectionMatrixFOV(90, 4 / 3, 0.01, 1000)
    M = np.asarray(proj).reshape(4, 4).T @ np.asarray(view).reshape(4, 4).T
    out = []
    for pt in points:
        clip = M @ np.array([pt[0], pt[1], pt[2], 1.0])
        assert clip[3] > 0                               # in front of the camera
        out.append(clip[:2] / clip[3])
    return np.array(out)


def test_teleop_window_frames_the_workspace_and_turns_the_previews_off():
    """Issue 32, item 3: the window a demonstrator works in (screenshots under Xvfb in the
    issue); no display needed here, the calls are what is checked."""
    from dpkit.record.teleop import WINDOW_CAMERA, TeleopWindow
    cfg = PushCubeConfig()
    for sliders in (True, False):
        gui = CallLog()
        TeleopWindow(gui, cfg, goal=5, sliders=sliders).setup()
        flags = dict(a for a, _ in gui.named("configureDebugVisualizer"))
        assert flags[p.COV_ENABLE_RGB_BUFFER_PREVIEW] == 0
        assert flags[p.COV_ENABLE_DEPTH_BUFFER_PREVIEW] == 0
        assert flags[p.COV_ENABLE_SEGMENTATION_MARK_PREVIEW] == 0
        assert flags[p.COV_ENABLE_GUI] == int(sliders)   # the side panel holds the sliders
        (_, camera), = gui.named("resetDebugVisualizerCamera")
        assert camera == WINDOW_CAMERA and camera["cameraDistance"] <= 1.5
    # Start region, target and the arm (base, shoulder) in view, between the slider mode's side panels
    # (about a quarter of the width each).
    (x0, x1), (y0, y1) = cfg.start_x, cfg.start_y
    ndc = _on_screen(WINDOW_CAMERA, [(x0, y0, 0), (x1, y0, 0), (x1, y1, 0), (x0, y1, 0),
                                     (*cfg.target, 0), (0, 0, 0), (0, 0, 0.6)])
    assert np.all(np.abs(ndc[:, 0]) < 0.5) and np.all(np.abs(ndc[:, 1]) < 0.95)
    # ... and large: the start region spans a fifth of the width at least (it was a few pixels).
    assert ndc[:4, 0].max() - ndc[:4, 0].min() > 0.4


def test_teleop_window_draws_region_target_keys_and_count():
    from dpkit.record.teleop import TeleopWindow
    cfg = PushCubeConfig()
    gui = CallLog()
    TeleopWindow(gui, cfg, goal=3, sliders=False).draw(kept=1, attempts=2)
    lines = np.array([a[0] + a[1] for a, _ in gui.named("addUserDebugLine")])
    (x0, x1), (y0, y1) = cfg.start_x, cfg.start_y
    rect = [tuple(np.round(line[:2], 6)) for line in lines[:4]]
    assert rect == [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]                  # the start region
    ring = np.linalg.norm(lines[4:, :2] - np.asarray(cfg.target), axis=1)
    assert len(ring) >= 16 and np.allclose(ring, ring[0]) and ring[0] > cfg.success_radius
    assert np.all(lines[:, 2] > 0)                                              # above the table
    texts = [a[0] for a, _ in gui.named("addUserDebugText")]
    assert any("r = reset" in t and "q = quit" in t for t in texts)
    assert "episodes kept 1/3, attempts 2" in texts
    flags = [a for a, _ in gui.named("configureDebugVisualizer")]
    assert flags[0] == (p.COV_ENABLE_RENDERING, 0) and flags[-1] == (p.COV_ENABLE_RENDERING, 1)


def test_session_redraws_the_window_after_every_reset_with_the_counts(env, tmp_path):
    class Window:
        def __init__(self):
            self.log = []

        def pause(self):
            self.log.append("pause")

        def draw(self, kept, attempts):
            self.log.append((kept, attempts))

    store = EpisodeStore.create(tmp_path / "w.zarr", {"env_config": {}})
    window = Window()
    TeleopSession(env, ExpertHand(env), store, seeds=range(100, 200), window=window).run(max_episodes=2)
    # r-reset at attempt 0, then two successes: counts before each of the three episodes.
    assert window.log == ["pause", (0, 0), "pause", (0, 1), "pause", (1, 2)]


def test_teleop_window_calls_are_harmless_without_a_display(env):
    """In DIRECT mode (the tests, CI) the debug-visualizer calls do nothing and raise nothing."""
    from dpkit.record.teleop import TeleopWindow
    window = TeleopWindow(env.c, env.cfg, goal=2, sliders=True)
    window.setup()
    window.pause()
    window.draw(kept=0, attempts=0)
    env.reset(seed=0)


def test_a_key_tap_shorter_than_a_poll_counts_once():
    """pybullet keeps one state per key: a quick tap can arrive as a bare KEY_WAS_RELEASED
    (seen under Xvfb, where 'r' presses got lost); a held key counts once."""
    from dpkit.record.teleop import _key_triggered
    gui, down = FakeGUI(), set()
    gui.keys = {ord("r"): p.KEY_WAS_RELEASED}
    assert _key_triggered(gui, "rq", down) == {"r"}
    for state, expected in ((p.KEY_WAS_TRIGGERED | p.KEY_IS_DOWN, {"q"}), (p.KEY_IS_DOWN, set()),
                            (p.KEY_WAS_RELEASED, set()), (p.KEY_WAS_TRIGGERED | p.KEY_WAS_RELEASED, {"q"})):
        gui.keys = {ord("q"): state}
        assert _key_triggered(gui, "rq", down) == expected
    assert down == set()
