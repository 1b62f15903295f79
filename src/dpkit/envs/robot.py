"""The Franka Panda from ``pybullet_data``: loading, inverse kinematics, motor commands.

The end effector is the ``panda_grasptarget`` link between the closed fingertips,
held at a fixed height above the table. Close to the base the Panda cannot reach
that height with the hand pointing straight down (joint 4 hits its limit below
r ≈ 0.3 m), so the hand is tilted radially outwards by up to ``MAX_TILT`` there.

IK runs on a second, private DIRECT client holding a copy of the arm, seeded with
the real arm's joint angles and iterated until the residual is below 0.1 mm. The
simulated arm is never teleported for IK.
"""

from __future__ import annotations

import numpy as np
from dpkit.envs._bullet import connect, p

ARM_JOINTS = list(range(7))
FINGER_JOINTS = [9, 10]
EE_LINK = 11
LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
REST = np.array([0.0, -0.3, 0.0, -2.4, 0.0, 2.1, 0.785])
FORCES = [87.0] * 4 + [12.0] * 3
MAX_TILT = np.deg2rad(30.0)
TILT_FULL_R, TILT_NONE_R = 0.24, 0.36
URDF = "franka_panda/panda.urdf"


def hand_orientation(x: float, y: float) -> tuple[float, ...]:
    """Quaternion of the hand at EE position (x, y): down, yawed radially,
    tilted outwards near the base."""
    r = float(np.hypot(x, y))
    tilt = MAX_TILT * float(np.clip((TILT_NONE_R - r) / (TILT_NONE_R - TILT_FULL_R), 0.0, 1.0))
    yaw = float(np.arctan2(y, x)) if r > 1e-6 else 0.0
    q_yaw = p.getQuaternionFromEuler([0.0, 0.0, yaw])
    q_tilt = p.getQuaternionFromEuler([0.0, tilt, 0.0])
    q_down = p.getQuaternionFromEuler([np.pi, 0.0, 0.0])
    _, q = p.multiplyTransforms([0, 0, 0], q_tilt, [0, 0, 0], q_down)
    _, q = p.multiplyTransforms([0, 0, 0], q_yaw, [0, 0, 0], q)
    return q


class IKSolver:
    """Position + orientation IK for the Panda's grasp target on a private client."""

    def __init__(self, tolerance: float = 1e-4, max_rounds: int = 6):
        self.client = connect()
        self.arm = self.client.loadURDF(URDF, [0, 0, 0], useFixedBase=True)
        self.tolerance = tolerance
        self.max_rounds = max_rounds
        self._ranges = list(UPPER - LOWER)

    def solve(self, xyz, seed: np.ndarray) -> tuple[np.ndarray, float]:
        """Joint angles placing the EE at ``xyz``, starting from ``seed``; and the residual (m)."""
        c = self.client
        for j, q in zip(ARM_JOINTS, seed):
            c.resetJointState(self.arm, j, float(q))
        orn = hand_orientation(xyz[0], xyz[1])
        q = np.asarray(seed, dtype=np.float64)
        err = np.inf
        for _ in range(self.max_rounds):
            sol = c.calculateInverseKinematics(
                self.arm, EE_LINK, list(map(float, xyz)), orn,
                lowerLimits=list(LOWER), upperLimits=list(UPPER), jointRanges=self._ranges,
                restPoses=list(REST), maxNumIterations=100, residualThreshold=1e-6)
            q = np.clip(np.asarray(sol[:7]), LOWER, UPPER)
            for j, qj in zip(ARM_JOINTS, q):
                c.resetJointState(self.arm, j, float(qj))
            pos = c.getLinkState(self.arm, EE_LINK, computeForwardKinematics=True)[4]
            err = float(np.linalg.norm(np.asarray(pos) - np.asarray(xyz)))
            if err < self.tolerance:
                break
        return q, err

    def forward(self, q: np.ndarray) -> np.ndarray:
        """EE position for joint angles ``q``."""
        for j, qj in zip(ARM_JOINTS, q):
            self.client.resetJointState(self.arm, j, float(qj))
        return np.asarray(self.client.getLinkState(self.arm, EE_LINK, computeForwardKinematics=True)[4])

    def close(self) -> None:
        try:
            self.client.disconnect()
        except p.error:
            pass


class Panda:
    """The simulated arm in the task's client."""

    def __init__(self, client):
        self.c = client
        self.ik = IKSolver()
        self.joint_target = REST.copy()
        self.load()

    def load(self) -> None:
        """(Re)load the arm into the task's client, e.g. after ``resetSimulation``."""
        self.uid = self.c.loadURDF(URDF, [0, 0, 0], useFixedBase=True)

    def reset(self, q: np.ndarray) -> None:
        for j, qj in zip(ARM_JOINTS, q):
            self.c.resetJointState(self.uid, j, float(qj), 0.0)
        for j in FINGER_JOINTS:
            self.c.resetJointState(self.uid, j, 0.0, 0.0)
        self.joint_target = np.asarray(q, dtype=np.float64).copy()
        self.command(self.joint_target)

    def command(self, q: np.ndarray) -> None:
        """Send joint position targets (held until the next command)."""
        q = np.clip(np.asarray(q, dtype=np.float64), LOWER, UPPER)
        self.joint_target = q
        self.c.setJointMotorControlArray(self.uid, ARM_JOINTS, p.POSITION_CONTROL,
                                         targetPositions=list(q), forces=FORCES)
        self.c.setJointMotorControlArray(self.uid, FINGER_JOINTS, p.POSITION_CONTROL,
                                         targetPositions=[0.0, 0.0], forces=[20.0, 20.0])

    def joints(self) -> np.ndarray:
        return np.array([s[0] for s in self.c.getJointStates(self.uid, ARM_JOINTS)])

    def ee_pos(self) -> np.ndarray:
        return np.asarray(self.c.getLinkState(self.uid, EE_LINK, computeForwardKinematics=True)[4])

    def hand_pose(self):
        state = self.c.getLinkState(self.uid, EE_LINK, computeForwardKinematics=True)
        return state[4], state[5]

    def close(self) -> None:
        self.ik.close()
