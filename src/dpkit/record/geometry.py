"""Pushing geometry shared by the scripted experts.

All points are table-plane (x, y) in metres. The pusher (closed Panda fingertips)
touches the cube when the EE is ``CONTACT`` behind the cube centre along the push
direction (half the cube plus the fingertip's thickness, measured in the sim).
For another cube size every clearance grows by ``grow`` = the change of the half size
(0 for the standard 5 cm cube, which leaves its demonstrations unchanged).
"""

from __future__ import annotations

import numpy as np

CONTACT = 0.035     # EE-to-cube-centre distance while pushing a 5 cm cube
STANDOFF = 0.022    # extra gap before a push starts
ORBIT = 0.078       # radius for going around the cube
SAFE = 0.064        # closest an EE path may pass the cube centre when not pushing
STANDARD_CUBE = 0.05


def size_offset(cube_size: float) -> float:
    """How much further the pusher must stay from the centre of a cube of ``cube_size``."""
    return (cube_size - STANDARD_CUBE) / 2


def unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else np.array([1.0, 0.0])


def perp(d: np.ndarray) -> np.ndarray:
    return np.array([-d[1], d[0]])


def segment_distance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """Distance from point c to segment ab."""
    ab = b - a
    t = float(np.clip(np.dot(c - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(a + t * ab - c))


def in_contact(ee: np.ndarray, cube: np.ndarray, d: np.ndarray, lat_tol: float = 0.02,
               grow: float = 0.0) -> bool:
    """Whether the EE sits behind the cube (between touching it and the pre-push
    point), ready to push along unit direction d."""
    e = ee - cube
    along = -float(np.dot(e, d))
    lat = float(np.dot(e, perp(d)))
    contact = CONTACT + grow
    return contact - 0.010 < along < contact + STANDOFF + 0.008 and abs(lat) < lat_tol


def approach_point(ee: np.ndarray, cube: np.ndarray, d: np.ndarray, step: float,
                   orbit: float = ORBIT, grow: float = 0.0) -> np.ndarray:
    """Next EE waypoint on the way to the pre-push point behind the cube, going
    around the cube (on a circle of radius ``orbit``) when the straight path would hit it."""
    pre = cube - d * (CONTACT + grow + STANDOFF)
    e = ee - cube
    r = float(np.linalg.norm(e))
    th_e = float(np.arctan2(e[1], e[0]))
    th_p = float(np.arctan2(-d[1], -d[0]))
    dth = (th_p - th_e + np.pi) % (2 * np.pi) - np.pi
    # Already behind the cube (within 25 degrees), or a clear straight path: go straight.
    if abs(dth) < np.deg2rad(25) or segment_distance(ee, pre, cube) >= SAFE + grow:
        return pre
    if r > orbit * 1.25:
        # Far away: head for a point on the orbit circle, at most 80 degrees round.
        th = th_e + float(np.clip(dth, -np.deg2rad(80), np.deg2rad(80)))
        return cube + orbit * np.array([np.cos(th), np.sin(th)])
    max_dth = step / max(orbit, 1e-3)
    th = th_e + float(np.clip(dth, -max_dth, max_dth))
    radius = min(orbit, r + step) if r < orbit else max(orbit, r - step)
    return cube + radius * np.array([np.cos(th), np.sin(th)])


def pursuit_aim(start: np.ndarray, goal: np.ndarray, cube: np.ndarray, lookahead: float) -> np.ndarray:
    """Pure-pursuit aim point for pushing the cube along the line start -> goal:
    the point ``lookahead`` ahead of the cube's projection on the line (the goal
    itself once it is closer). Pushing towards it pulls a drifting cube back onto
    the line much faster than pushing straight at a distant goal."""
    u = unit(goal - start)
    along = float(np.dot(cube - start, u))
    length = float(np.linalg.norm(goal - start))
    if length < 1e-6 or length - along <= lookahead:
        return goal
    return start + u * max(along + lookahead, 0.0)


def limit_step(cmd: np.ndarray, desired: np.ndarray, max_step: float) -> np.ndarray:
    delta = desired - cmd
    n = float(np.linalg.norm(delta))
    return desired.copy() if n <= max_step else cmd + delta * (max_step / n)
