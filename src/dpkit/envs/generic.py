"""Any registered Gymnasium env behind the interface dpkit's recorder and evaluator use.

A :class:`GymConfig` says which env to make and how a policy talks to it, all as
data (nothing in it is executed):

* ``obs`` maps each policy/store key to a source in the env's observation:
  ``KEY`` (a key of a Dict observation, ``a/b`` for nested Dicts), ``*`` (the whole
  Box observation), either followed by a slice of the last axis (``KEY[0:2]``,
  ``[2:4]``, ``[3]``), or ``render`` (an image from ``env.render()``; the env is made
  with ``render_mode="rgb_array"``). Left empty, every key of a Dict observation
  maps to itself and a Box observation to ``observation``.
* ``action``: env action = clip(policy action * scale + offset) to the action space.
* ``success``: ``info[key]`` truthy, or compared with a threshold, or ``terminated``.

:class:`GymEnv` wraps the env: ``reset``/``step`` return the mapped observation (a
dict of arrays), ``info["is_success"]`` follows the rule above, and
``render_frames = False`` skips rendering for the steps whose images no
prediction uses (as the push-cube env does).
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dpkit.config import DpkitError, _parse_scalar_text

SUCCESS_OPS = ("truthy", ">=", "<=", ">", "<", "==")
_SOURCE = re.compile(r"^(?P<key>[^\[\]]*?)\s*(\[(?P<a>-?\d*)(?P<colon>:)?(?P<b>-?\d*)\])?$")


@dataclass
class ActionMap:
    """Env action = clip(policy action * scale + offset); one value or one per dimension."""

    scale: list[float] = field(default_factory=list)      # empty: 1
    offset: list[float] = field(default_factory=list)     # empty: 0
    clip: bool = True                                     # to the action space's bounds


@dataclass
class SuccessRule:
    """When an episode counts as a success (checked after every step)."""

    source: str = "info"          # info | terminated
    key: str = "is_success"       # the info key (source info)
    op: str = "truthy"            # truthy | >= | <= | > | < | ==
    threshold: float = 0.0

    def validate(self) -> None:
        if self.source not in ("info", "terminated"):
            raise DpkitError(f"success.source '{self.source}' is not one of info, terminated")
        if self.op not in SUCCESS_OPS:
            raise DpkitError(f"success.op '{self.op}' is not one of {', '.join(SUCCESS_OPS)}")

    def __call__(self, terminated: bool, info: dict) -> bool:
        if self.source == "terminated":
            return bool(terminated)
        if self.key not in info:
            return False
        value = info[self.key]
        if self.op == "truthy":
            return bool(np.all(value))
        x, t = float(np.asarray(value, dtype=np.float64).reshape(-1)[0]), self.threshold
        return {">=": x >= t, "<=": x <= t, ">": x > t, "<": x < t, "==": x == t}[self.op]


@dataclass
class GymConfig:
    """A Gymnasium env and how a policy's inputs and actions map onto it."""

    env_id: str = ""
    env_module: str = ""                   # imported first (it registers env_id)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    obs: dict[str, str] = field(default_factory=dict)     # policy key -> source (see module doc)
    image_size: list[int] = field(default_factory=list)  # [H, W] resize of image inputs; empty: as they come
    action: ActionMap = field(default_factory=ActionMap)
    success: SuccessRule = field(default_factory=SuccessRule)
    stop_on_success: bool = True
    max_steps: int = 0                     # 0: the env's registered limit (else 1000)

    def validate(self) -> None:
        # Command-line values arrive as text: read them as YAML scalars, as every typed field is.
        self.env_kwargs = {k: _parse_scalar_text(v) if isinstance(v, str) else v for k, v in self.env_kwargs.items()}
        if self.image_size and len(self.image_size) != 2:
            raise DpkitError("gym.image_size must be [H, W]")
        if self.max_steps < 0 or any(n < 1 for n in self.image_size):
            raise DpkitError("gym.max_steps must be 0 (the env's limit) or more, gym.image_size positive")
        for key, src in self.obs.items():
            parse_source(src, key)
        self.success.validate()

    # What the evaluator's summary reports about an env's clock: no latency is charged.
    time_limit_s = None
    latency = "none"
    fixed_latency_s = 0.0


def parse_source(src: str, key: str = "") -> tuple[str, slice | int | None]:
    """``"pos[0:2]"`` -> ("pos", slice(0, 2)); ``"*"`` and ``""`` are the whole observation."""
    m = _SOURCE.match(str(src).strip())
    if not m:
        raise DpkitError(f"gym.obs.{key}: cannot read source '{src}' (KEY, KEY[a:b], *, [a:b] or render)")
    name = m.group("key").strip()
    if m.group("a") is None and m.group("b") is None:
        return name, None
    a, b = m.group("a"), m.group("b")
    if m.group("colon"):
        return name, slice(int(a) if a else None, int(b) if b else None)
    if not a:
        raise DpkitError(f"gym.obs.{key}: empty index in '{src}'")
    return name, int(a)


def import_env_module(name: str) -> None:
    if not name:
        return
    try:
        importlib.import_module(name)
    except ModuleNotFoundError as exc:
        if exc.name and (name == exc.name or name.startswith(exc.name + ".")):
            raise DpkitError(f"cannot import env module '{name}' (is it installed or on PYTHONPATH?)") from None
        raise


def _is_image_space(space) -> bool:
    return getattr(space, "dtype", None) == np.uint8 and len(getattr(space, "shape", ()) or ()) == 3


def default_obs_map(space) -> dict[str, str]:
    """Every leaf of a Dict observation to itself (nested: ``a.b`` <- ``a/b``); a Box to ``observation``."""
    from gymnasium import spaces
    if isinstance(space, spaces.Dict):
        out = {}

        def walk(sp, path):
            for k, sub in sp.spaces.items():
                if isinstance(sub, spaces.Dict):
                    walk(sub, path + [k])
                else:
                    out[".".join(path + [k])] = "/".join(path + [k])
        walk(space, [])
        return out
    return {"observation": "*"}


def _resize(img: np.ndarray, size: list[int]) -> np.ndarray:
    """Nearest-neighbour resize (H, W, C) -> (size[0], size[1], C); no extra dependency."""
    h, w = img.shape[:2]
    rows = (np.arange(size[0]) * h // size[0]).clip(0, h - 1)
    cols = (np.arange(size[1]) * w // size[1]).clip(0, w - 1)
    return img[rows][:, cols]


class GymEnv:
    """A Gymnasium env seen through a :class:`GymConfig`."""

    def __init__(self, cfg: GymConfig):
        import gymnasium as gym

        cfg.validate()
        if not cfg.env_id:
            raise DpkitError("a gymnasium env needs an id (--env-id ID)")
        import_env_module(cfg.env_module)
        renders = any(parse_source(s)[0] == "render" for s in cfg.obs.values())
        kwargs = dict(cfg.env_kwargs)
        if renders:
            kwargs.setdefault("render_mode", "rgb_array")
        try:
            self.env = gym.make(cfg.env_id, **kwargs)
        except gym.error.Error as exc:
            hint = "" if cfg.env_module else " (pass --env-module M to import the package that registers it)"
            raise DpkitError(f"cannot make gymnasium env '{cfg.env_id}': {exc}{hint}") from None
        self.cfg = cfg
        self.obs_map = dict(cfg.obs) or default_obs_map(self.env.observation_space)
        self._sources = {k: parse_source(v, k) for k, v in self.obs_map.items()}
        spec_steps = getattr(self.env.spec, "max_episode_steps", None)
        self.max_steps = int(cfg.max_steps or spec_steps or 1000)
        space = self.env.action_space
        if not hasattr(space, "shape") or space.shape is None or len(space.shape) != 1:
            raise DpkitError(f"env '{cfg.env_id}': dpkit policies need a 1-D Box action space, got {space}")
        self.action_dim = int(space.shape[0])
        self._scale = self._per_dim(cfg.action.scale, 1.0, "scale")
        self._offset = self._per_dim(cfg.action.offset, 0.0, "offset")
        self._low = np.asarray(getattr(space, "low", -np.inf), dtype=np.float64)
        self._high = np.asarray(getattr(space, "high", np.inf), dtype=np.float64)
        self.render_frames = True
        self.steps = 0
        self.last_raw = None

    def _per_dim(self, values: list[float], default: float, name: str) -> np.ndarray:
        if not values:
            return np.full(self.action_dim, default)
        if len(values) not in (1, self.action_dim):
            raise DpkitError(f"gym.action.{name} has {len(values)} values; the action has {self.action_dim}")
        return np.broadcast_to(np.asarray(values, dtype=np.float64), (self.action_dim,)).copy()

    # ------------------------------------------------------------ observations
    def image_keys(self) -> list[str]:
        """The mapped keys that are images (uint8 H x W x C)."""
        from gymnasium import spaces
        out = []
        for key, (name, idx) in self._sources.items():
            if name == "render":
                out.append(key)
                continue
            space = self.env.observation_space
            if isinstance(space, spaces.Dict) and name not in ("", "*"):
                for part in name.split("/"):
                    space = space.spaces.get(part) if isinstance(space, spaces.Dict) else None
            if idx is None and space is not None and _is_image_space(space):
                out.append(key)
        return out

    def observe(self, raw) -> dict[str, np.ndarray]:
        out = {}
        for key, (name, idx) in self._sources.items():
            if name == "render":
                if not self.render_frames:
                    continue
                value = self.env.render()
                if value is None:
                    raise DpkitError(f"env '{self.cfg.env_id}' rendered nothing for '{key}' (needs rgb_array)")
            elif name in ("", "*"):
                value = raw
            else:
                value = raw
                for part in name.split("/"):
                    if not isinstance(value, dict) or part not in value:
                        have = ", ".join(raw.keys()) if isinstance(raw, dict) else "a Box observation"
                        raise DpkitError(f"gym.obs.{key}: the observation has no '{name}' (it has {have})")
                    value = value[part]
            value = np.asarray(value)
            if idx is not None:
                value = np.atleast_1d(value[..., idx])
            if value.dtype == np.uint8 and value.ndim == 3:
                if self.cfg.image_size:
                    value = _resize(value, self.cfg.image_size)
                out[key] = np.ascontiguousarray(value)
            else:
                out[key] = np.asarray(value, dtype=np.float32).reshape(-1)
        return out

    # ------------------------------------------------------------ actions
    def to_env_action(self, action: np.ndarray) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64).reshape(-1) * self._scale + self._offset
        if self.cfg.action.clip:
            a = np.clip(a, self._low, self._high)
        return a.astype(self.env.action_space.dtype or np.float32)

    def to_policy_action(self, env_action: np.ndarray) -> np.ndarray:
        """The inverse map (for recording an expert that acts in env units)."""
        a = np.asarray(env_action, dtype=np.float64).reshape(-1)
        if self.cfg.action.clip:
            a = np.clip(a, self._low, self._high)
        return ((a - self._offset) / self._scale).astype(np.float32)

    # ------------------------------------------------------------ episode
    def reset(self, seed: int | None = None):
        raw, info = self.env.reset(seed=None if seed is None else int(seed) % (2 ** 32))
        if seed is not None:
            self.env.action_space.seed(int(seed) % (2 ** 32))
        self.steps = 0
        self.last_raw = raw
        return self.observe(raw), self._info(False, info)

    def step(self, action: np.ndarray, env_units: bool = False):
        """One env step with a policy action (``env_units``: already an env action).
        ``truncated`` also when the step limit is reached; ``terminated`` also on
        success when ``stop_on_success``."""
        a = np.asarray(action) if env_units else self.to_env_action(action)
        if env_units and self.cfg.action.clip:
            a = np.clip(np.asarray(a, dtype=np.float64), self._low, self._high).astype(self.env.action_space.dtype)
        raw, reward, terminated, truncated, info = self.env.step(a)
        self.steps += 1
        self.last_raw = raw
        info = self._info(terminated, info)
        if info["is_success"] and self.cfg.stop_on_success:
            terminated = True
        if self.steps >= self.max_steps:
            truncated = True
        return self.observe(raw), float(reward), bool(terminated), bool(truncated), info

    def _info(self, terminated: bool, info: dict) -> dict:
        info = dict(info)
        info["is_success"] = bool(self.cfg.success(terminated, info))
        info["steps"] = self.steps
        return info

    @property
    def fps(self) -> float:
        return float((getattr(self.env, "metadata", None) or {}).get("render_fps") or 0.0)

    def close(self) -> None:
        self.env.close()
