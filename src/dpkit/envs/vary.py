"""Per-episode variations of the push-cube task: generalisation tests and augmentation.

A variation spec is a list of items, each ``KEY=VALUE`` or the name of a set::

    cube_color=random,light=random        # two keys, default distributions
    colour-shift                          # a named set (SETS below)
    colour-shift,cube_size=0.04:0.06      # a set plus a key; later items win

Values: ``random`` (the key's default distribution, see ``SCALARS`` and the
functions below), ``LO:HI`` (uniform) or a number for scalars, ``R/G/B`` for a
fixed colour, ``X/Y/Z`` for a fixed light direction, a jitter scale in metres for
``camera``, ``on`` for a distractor at its configured place.

Every draw is a function of the episode seed alone: each key has its own generator
seeded by ``(episode seed, key)``, so an episode's variation does not depend on
the worker that runs it, on the episodes before it, or on which other keys are
varied. An empty spec draws nothing and leaves the env bit-identical to the plain task.
"""

from __future__ import annotations

import colorsys
import math
import zlib
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from dpkit.config import DpkitError

_TAG = 0x76617279      # "vary": keeps these generators apart from any other use of the seed

# Scalar keys: the config field of the same name, its default range for ``random`` and its
# allowed bounds.
SCALARS = {
    # Above ~6 cm the Panda's hand starts to hit the cube and the scripted experts fail.
    "cube_size": ((0.04, 0.06), (0.02, 0.10)),
    "cube_mass": ((0.1, 0.4), (0.01, 5.0)),
    "cube_friction": ((0.3, 0.8), (0.0, 2.0)),
    "light_intensity": ((0.5, 1.5), (0.05, 3.0)),
}
# Colours as HSV ranges (hue, saturation, value). Cube and distractor stay saturated, the
# table stays muted: the ranges are disjoint, so a segmentation image still tells the
# objects apart, and neither reaches the robot's light grey or the black background.
CUBE_HSV = ((0.0, 1.0), (0.6, 1.0), (0.5, 0.95))
TABLE_HSV = ((0.0, 1.0), (0.0, 0.35), (0.3, 0.75))
COLOURS = {"cube_color": CUBE_HSV, "table_color": TABLE_HSV}
LIGHT_ELEVATION_DEG = (35.0, 80.0)
CAMERA_JITTER = 0.03                   # m on the eye, half of it on the look-at point
DISTRACTOR_X = (0.45, 0.70)
DISTRACTOR_ABS_Y = (0.18, 0.38)
DISTRACTOR_SIZE = (0.03, 0.06)

KEYS = (*SCALARS, *COLOURS, "light_direction", "light", "camera", "distractor")

SETS = {
    "none": (),
    "colour-shift": ("cube_color=random", "table_color=random"),
    "lighting": ("light=random",),
    "camera": ("camera=random",),
    "distractor": ("distractor=random",),
    "cube-size": ("cube_size=random",),
    "cube-small": ("cube_size=0.04:0.045",),
    "cube-large": ("cube_size=0.055:0.06",),
    "physics": ("cube_mass=random", "cube_friction=random"),
}
SETS["appearance"] = SETS["colour-shift"] + SETS["lighting"] + SETS["camera"] + SETS["distractor"]
SETS["all"] = SETS["appearance"] + SETS["cube-size"] + SETS["physics"]
ALIASES = {"color-shift": "colour-shift"}


@dataclass(frozen=True)
class Rule:
    """How one key is drawn: ``mode`` is fixed | uniform | random | jitter."""

    mode: str
    args: tuple[float, ...] = ()

    def describe(self) -> Any:
        if self.mode == "fixed":
            if not self.args:
                return "on"
            return list(self.args) if len(self.args) != 1 else self.args[0]
        if self.mode == "uniform":
            return {"uniform": list(self.args)}
        if self.mode == "jitter":
            return {"jitter": self.args[0]}
        return "random"


def _numbers(text: str, sep: str, n: int, where: str) -> tuple[float, ...]:
    parts = text.split(sep)
    try:
        values = tuple(float(x) for x in parts)
    except ValueError:
        values = ()
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise DpkitError(f"vary: {where}: expected {n} numbers separated by '{sep}', got '{text}'")
    return values


def _rule(key: str, value: str) -> Rule:
    where = f"{key}={value}"
    if key in SCALARS:
        _, (lo_ok, hi_ok) = SCALARS[key]
        if value == "random":
            return Rule("uniform", SCALARS[key][0])
        if ":" in value:
            lo, hi = _numbers(value, ":", 2, where)
            if lo > hi:
                raise DpkitError(f"vary: {where}: low {lo} above high {hi}")
        else:
            lo = hi = _numbers(value, ":", 1, where)[0]
        if lo < lo_ok or hi > hi_ok:
            raise DpkitError(f"vary: {where}: {key} must lie in [{lo_ok}, {hi_ok}]")
        return Rule("fixed", (lo,)) if lo == hi else Rule("uniform", (lo, hi))
    if key in COLOURS:
        if value == "random":
            return Rule("random")
        rgb = _numbers(value, "/", 3, where)
        if not all(0.0 <= v <= 1.0 for v in rgb):
            raise DpkitError(f"vary: {where}: colour components must lie in [0, 1]")
        return Rule("fixed", rgb)
    if key == "light_direction":
        if value == "random":
            return Rule("random")
        d = _numbers(value, "/", 3, where)
        if not any(d):
            raise DpkitError(f"vary: {where}: the light direction must not be zero")
        return Rule("fixed", d)
    if key == "camera":
        scale = CAMERA_JITTER if value == "random" else _numbers(value, ":", 1, where)[0]
        if not 0.0 <= scale <= 0.2:
            raise DpkitError(f"vary: {where}: the camera jitter must lie in [0, 0.2] m")
        return Rule("jitter", (scale,))
    if key == "distractor":
        if value not in ("random", "on"):
            raise DpkitError(f"vary: {where}: expected distractor=random or distractor=on")
        return Rule("random" if value == "random" else "fixed")
    raise DpkitError(f"vary: unknown key '{key}' (keys: {', '.join(KEYS)})")


def parse(items: Sequence[str]) -> dict[str, Rule]:
    """The rules of a spec (``[]`` for none); a bad item raises a one-line DpkitError."""
    rules: dict[str, Rule] = {}
    for raw in items:
        item = str(raw).strip()
        if not item:
            continue
        if "=" not in item:
            name = ALIASES.get(item, item)
            if name not in SETS:
                raise DpkitError(f"vary: unknown variation set '{item}' (sets: {', '.join(SETS)}; "
                                 f"or KEY=VALUE with KEY one of {', '.join(KEYS)})")
            rules.update(parse(SETS[name]))
            continue
        key, _, value = (s.strip() for s in item.partition("="))
        if key == "light":                   # shorthand for both light keys
            if value != "random":
                raise DpkitError(f"vary: {item}: 'light' only takes 'random' "
                                 f"(use light_direction=X/Y/Z, light_intensity=V)")
            rules["light_direction"] = _rule("light_direction", "random")
            rules["light_intensity"] = _rule("light_intensity", "random")
            continue
        rules[key] = _rule(key, value)
    return rules


def describe(items: Sequence[str]) -> dict[str, Any]:
    """The resolved spec as plain JSON (stored beside recordings and results)."""
    return {k: r.describe() for k, r in parse(items).items()}


def _rng(seed: int, key: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), _TAG, zlib.crc32(key.encode())])


def _hsv(rng: np.random.Generator, ranges) -> tuple[float, float, float]:
    h, s, v = (float(rng.uniform(lo, hi)) for lo, hi in ranges)
    return tuple(round(c, 6) for c in colorsys.hsv_to_rgb(h % 1.0, s, v))


def draw(items: Sequence[str], seed: int, base) -> dict[str, Any]:
    """The config overrides of the episode with ``seed`` under spec ``items``; ``base`` is the
    plain config (camera jitter and the distractor's colour are relative to it)."""
    rules = parse(items)
    out: dict[str, Any] = {}
    for key in KEYS:                       # fixed order; each key has its own generator
        rule = rules.get(key)
        if rule is None:
            continue
        rng = _rng(seed, key)
        if rule.mode == "fixed" and key != "distractor":
            out[key] = rule.args[0] if len(rule.args) == 1 else tuple(rule.args)
        elif key in SCALARS:
            out[key] = float(rng.uniform(*rule.args))
        elif key in COLOURS:
            out[key] = _hsv(rng, COLOURS[key])
        elif key == "light_direction":
            az = rng.uniform(-math.pi, math.pi)
            el = math.radians(rng.uniform(*LIGHT_ELEVATION_DEG))
            out[key] = (math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el))
        elif key == "camera":
            j = rule.args[0]
            eye = np.asarray(base.camera_eye) + rng.uniform(-j, j, 3)
            look = np.asarray(base.camera_target) + rng.uniform(-j / 2, j / 2, 3)
            out["camera_eye"] = tuple(float(v) for v in eye)
            out["camera_target"] = tuple(float(v) for v in look)
        elif key == "distractor":
            out["distractor"] = True
            if rule.mode == "random":
                side = 1.0 if rng.uniform() < 0.5 else -1.0
                out["distractor_xy"] = (float(rng.uniform(*DISTRACTOR_X)),
                                        side * float(rng.uniform(*DISTRACTOR_ABS_Y)))
                out["distractor_size"] = float(rng.uniform(*DISTRACTOR_SIZE))
                # A hue well away from the cube's, so the two never look (or segment) alike.
                cube = out.get("cube_color", base.cube_color)
                hue = colorsys.rgb_to_hsv(*cube)[0] + rng.uniform(0.25, 0.75)
                s, v = rng.uniform(*CUBE_HSV[1]), rng.uniform(*CUBE_HSV[2])
                out["distractor_color"] = tuple(round(c, 6) for c in colorsys.hsv_to_rgb(hue % 1.0, s, v))
    return out


__all__ = ["SETS", "KEYS", "Rule", "parse", "describe", "draw"]
