"""Franka Panda reach with a wall the policy cannot see (PyBullet, DIRECT mode, headless).

* State (spec space, ``env.unwrapped.state``): end-effector (grasp target) position ``xyz``
  in metres, robot base at the origin, float64.
* Action: ``a in [-1, 1]^3`` (clipped), a Cartesian displacement ``max_step * a`` (default
  3 cm per axis). The proposed point is clipped to the workspace box, joint angles come from
  PyBullet's inverse kinematics (gripper pointing down) and are set kinematically (no
  dynamics integration: deterministic and fast).
* The wall (:data:`WALL`) blocks motion: a move whose straight segment meets the wall (inflated by
  ``margin``) or whose IK result leaves the workspace is rejected and the arm stays put. Only the
  end effector is checked against the wall; the rest of the arm may pass through it.
* Observation: ``(ee xyz, target xyz)`` float32 -- the wall is not in it.
* Reward 0 unless a task hook ``task(prev_states, states) -> (reward, terminated)`` on ``(N, 3)``
  arrays is given (same protocol as the rooms envs); truncated after ``max_episode_steps``.
* ``reset(options={"state": xyz, "target": xyz})`` as in the rooms envs (the start state is
  reached by IK; the achieved position, within 5 mm, becomes the state).

Spec (``envs/specs/panda_wall.toml``, the source of RED, GREEN and the formula):
``(achieve RED avoid WALL); (achieve GREEN avoid WALL)``; RED straddles the top of the wall (its
lower part is inside the wall, unreachable), GREEN lies behind the wall. The physical wall and
workspace are the constants here; the spec file's WALL and WORKSPACE must equal them (tested).
"""

from __future__ import annotations

import contextlib
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from envs.errors import EnvError

try:
    import pybullet as pb
    import pybullet_data
except ImportError as exc:  # the Panda scenario is an optional extra
    raise EnvError(
        "the Panda scenario needs PyBullet; install it with: pip install -e '.[panda]'"
    ) from exc
from envs.scenarios.specs import avoided, boxes_of, packaged_spec
from envs.types import FloatArray, Sampler, TaskFn, check_task_output
from spectrl.formula import format_formula

Box3 = tuple[tuple[float, float, float], tuple[float, float, float]]

#: the physics (the spec file's WALL / WORKSPACE describe these)
WORKSPACE: Box3 = ((0.25, -0.35, 0.05), (0.75, 0.35, 0.60))
WALL: Box3 = ((0.30, -0.03, 0.05), (0.70, 0.03, 0.40))
SPEC_FILE = "panda_wall.toml"


def _box3(name: str) -> Box3:
    ((lo, hi),) = boxes_of(packaged_spec(SPEC_FILE), name)
    return (lo[0], lo[1], lo[2]), (hi[0], hi[1], hi[2])


RED: Box3 = _box3("RED")
GREEN: Box3 = _box3("GREEN")
START_POINT = (0.50, -0.22, 0.15)
HOME_JOINTS = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785)
EE_LINK = 11  # panda_grasptarget
#: inverse-kinematics passes from the home pose when a state is set, more while it is
#: still farther than the tolerance (metres) from the state asked for
SET_PASSES = 8
MORE_PASSES = 56
SET_TOLERANCE = 5e-3
ARM_JOINTS = tuple(range(7))
PANDA_SPEC = format_formula(packaged_spec(SPEC_FILE).formula)


def complement_boxes_3d(outer: Box3, inner: Box3) -> tuple[Box3, ...]:
    """``outer`` minus the interior of ``inner`` as up to six closed boxes (slabs in x, then y
    within the x-range of ``inner``, then z)."""
    (ox0, oy0, oz0), (ox1, oy1, oz1) = outer
    (ix0, iy0, iz0), (ix1, iy1, iz1) = inner
    pieces: list[Box3] = [
        ((ox0, oy0, oz0), (ix0, oy1, oz1)),
        ((ix1, oy0, oz0), (ox1, oy1, oz1)),
        ((ix0, oy0, oz0), (ix1, iy0, oz1)),
        ((ix0, iy1, oz0), (ix1, oy1, oz1)),
        ((ix0, iy0, oz0), (ix1, iy1, iz0)),
        ((ix0, iy0, iz1), (ix1, iy1, oz1)),
    ]
    return tuple(b for b in pieces if all(b[0][k] < b[1][k] for k in range(3)))


#: Regions of the Panda scenario (same format as the rooms scenarios, 3-D boxes): the spec
#: file's, plus the derived ``NOT_WALL`` (the workspace minus the wall's interior).
PANDA_REGIONS: dict[str, tuple[Box3, ...]] = {
    **{k: (_box3(k),) for k in packaged_spec(SPEC_FILE).regions},
    **{
        f"NOT_{k}": complement_boxes_3d(WORKSPACE, _box3(k))
        for k in avoided(packaged_spec(SPEC_FILE).formula)
    },
}


def segment_hits_box(p0: FloatArray, p1: FloatArray, lo: FloatArray, hi: FloatArray) -> bool:
    """Whether the closed segment ``p0 -> p1`` meets the closed box ``[lo, hi]`` (slab test)."""
    d = p1 - p0
    t0, t1 = 0.0, 1.0
    for k in range(len(p0)):
        if d[k] == 0.0:
            if p0[k] < lo[k] or p0[k] > hi[k]:
                return False
            continue
        a = (lo[k] - p0[k]) / d[k]
        b = (hi[k] - p0[k]) / d[k]
        if a > b:
            a, b = b, a
        t0, t1 = max(t0, a), min(t1, b)
        if t0 > t1:
            return False
    return True


class PandaWallEnv(gym.Env[NDArray[np.float32], NDArray[np.float32]]):
    """See the module docstring."""

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        *,
        task: TaskFn | None = None,
        max_episode_steps: int = 100,
        max_step: float = 0.03,
        margin: float = 0.01,
        start: Sampler | tuple[float, float, float] | None = None,
        target: tuple[float, float, float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise EnvError(f"unsupported render_mode {render_mode!r}")
        if not (0 < max_step <= 0.1) or not (0 <= margin < 0.1) or max_episode_steps < 1:
            raise EnvError("need 0 < max_step <= 0.1, 0 <= margin < 0.1, max_episode_steps >= 1")
        self.render_mode = render_mode
        self.task = task
        self.max_episode_steps = int(max_episode_steps)
        self.max_step = float(max_step)
        self.margin = float(margin)
        self.start_source = start
        self.default_target = np.asarray(
            target if target is not None else np.mean(np.asarray(GREEN), axis=0), np.float64
        )
        self.ws_lo = np.asarray(WORKSPACE[0], np.float64)
        self.ws_hi = np.asarray(WORKSPACE[1], np.float64)
        self.wall_lo = np.asarray(WALL[0], np.float64) - self.margin
        self.wall_hi = np.asarray(WALL[1], np.float64) + self.margin
        lo = np.concatenate([self.ws_lo, self.ws_lo]).astype(np.float32)
        hi = np.concatenate([self.ws_hi, self.ws_hi]).astype(np.float32)
        self.observation_space = gym.spaces.Box(lo - 0.01, hi + 0.01, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self._client: int | None = pb.connect(pb.DIRECT)
        pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._client)
        self._robot = pb.loadURDF(
            "franka_panda/panda.urdf", useFixedBase=True, physicsClientId=self._client
        )
        half = (np.asarray(WALL[1]) - np.asarray(WALL[0])) / 2
        centre = (np.asarray(WALL[1]) + np.asarray(WALL[0])) / 2
        shape = pb.createVisualShape(
            pb.GEOM_BOX,
            halfExtents=half.tolist(),
            rgbaColor=[0.5, 0.5, 0.5, 0.6],
            physicsClientId=self._client,
        )
        pb.createMultiBody(
            baseMass=0,
            baseVisualShapeIndex=shape,
            basePosition=centre.tolist(),
            physicsClientId=self._client,
        )
        self._orn = pb.getQuaternionFromEuler([np.pi, 0.0, 0.0])
        self._lower = [
            pb.getJointInfo(self._robot, j, physicsClientId=self._client)[8] for j in ARM_JOINTS
        ]
        self._upper = [
            pb.getJointInfo(self._robot, j, physicsClientId=self._client)[9] for j in ARM_JOINTS
        ]
        self.state = np.asarray(START_POINT, np.float64)
        self.target = self.default_target.copy()
        self.steps = 0

    # -- kinematics -------------------------------------------------------------------------
    def _set_joints(self, q: Any) -> None:
        for j, v in zip(ARM_JOINTS, q, strict=True):
            pb.resetJointState(self._robot, j, float(v), physicsClientId=self._client)

    def _joints(self) -> list[float]:
        return [
            pb.getJointState(self._robot, j, physicsClientId=self._client)[0] for j in ARM_JOINTS
        ]

    def _ee(self) -> FloatArray:
        pos = pb.getLinkState(
            self._robot, EE_LINK, computeForwardKinematics=True, physicsClientId=self._client
        )[4]
        return np.asarray(pos, dtype=np.float64)

    def _ik(self, point: FloatArray, iters: int = 1) -> FloatArray:
        for _ in range(iters):
            q = pb.calculateInverseKinematics(
                self._robot,
                EE_LINK,
                point.tolist(),
                self._orn,
                lowerLimits=self._lower,
                upperLimits=self._upper,
                maxNumIterations=50,
                residualThreshold=1e-6,
                physicsClientId=self._client,
            )
            self._set_joints(np.clip(q[:7], self._lower, self._upper))
        return self._ee()

    def joints(self) -> FloatArray:
        """The arm's current joint angles ``(7,)``."""
        return np.asarray(self._joints(), dtype=np.float64)

    def snapshot(self) -> tuple[FloatArray, FloatArray, FloatArray, int]:
        """``(state, target, joints, steps)``: everything a later :meth:`restore` needs to
        continue this episode exactly (the env is kinematic: no velocities)."""
        return self.state.copy(), self.target.copy(), self.joints(), self.steps

    def restore(self, snap: tuple[FloatArray, FloatArray, FloatArray, int]) -> None:
        """Continue from a :meth:`snapshot` (used by :class:`envs.panda.vec_env.PandaVecEnv`
        to step many logical envs with one simulated arm)."""
        state, target, joints, steps = snap
        self._set_joints(joints)
        self.state = np.asarray(state, np.float64).copy()
        self.target = np.asarray(target, np.float64).copy()
        self.steps = int(steps)

    def _in_wall(self, p: FloatArray) -> bool:
        return bool(np.all(p >= self.wall_lo) and np.all(p <= self.wall_hi))

    # -- gymnasium API ----------------------------------------------------------------------
    def _obs(self) -> NDArray[np.float32]:
        return np.concatenate([self.state, self.target]).astype(np.float32)

    def _point(self, name: str, value: object) -> FloatArray:
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise EnvError(f"{name} must be a finite point of shape (3,), got {value!r}")
        if np.any(arr < self.ws_lo) or np.any(arr > self.ws_hi):
            raise EnvError(f"{name} {arr.tolist()} is outside the workspace {WORKSPACE}")
        return arr

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[NDArray[np.float32], dict[str, Any]]:
        super().reset(seed=seed)
        options = options or {}
        unknown = set(options) - {"state", "target"}
        if unknown:
            raise EnvError(f"unknown reset options {sorted(unknown)}")
        if "state" in options:
            start = self._point("options['state']", options["state"])
        elif callable(self.start_source):
            start = self._point(
                "sampled start",
                np.asarray(self.start_source(self.np_random, 1), np.float64).reshape(-1),
            )
        elif self.start_source is not None:
            start = self._point("start", self.start_source)
        else:
            start = np.asarray(START_POINT, np.float64)
        if self._in_wall(start):
            raise EnvError(f"start state {start.tolist()} is inside the wall")
        target = (
            self._point("options['target']", options["target"])
            if "target" in options
            else self.default_target.copy()
        )
        self._set_joints(HOME_JOINTS)
        ee = self._ik(start, iters=SET_PASSES)
        # states at the workspace's edges that the arm itself reached took up to 16 passes
        # from home (1 in 15 of a random walk's states); those that converge in 8 keep their
        # joints exactly, so runs that started before are unchanged
        extra = 0
        while np.linalg.norm(ee - start) > SET_TOLERANCE and extra < MORE_PASSES:
            ee, extra = self._ik(start), extra + 1
        if np.linalg.norm(ee - start) > SET_TOLERANCE:
            raise EnvError(
                f"start state {start.tolist()} is not reachable by the arm "
                f"(IK reached {ee.round(4).tolist()} after {SET_PASSES + extra} passes)"
            )
        self.state, self.target, self.steps = ee, target, 0
        return self._obs(), {"state": ee.copy()}

    def step(self, action: object) -> tuple[NDArray[np.float32], float, bool, bool, dict[str, Any]]:
        act = np.asarray(action, dtype=np.float64).reshape(-1)
        if act.shape != (3,) or not np.all(np.isfinite(act)):
            raise EnvError(f"action must be 3 finite numbers, got {action!r}")
        prev = self.state.copy()
        proposal = np.clip(prev + self.max_step * np.clip(act, -1.0, 1.0), self.ws_lo, self.ws_hi)
        blocked = segment_hits_box(prev, proposal, self.wall_lo, self.wall_hi)
        if not blocked:
            q_prev = self._joints()
            ee = self._ik(proposal)
            if (
                np.any(ee < self.ws_lo - 1e-3)
                or np.any(ee > self.ws_hi + 1e-3)
                or segment_hits_box(prev, ee, self.wall_lo, self.wall_hi)
            ):
                self._set_joints(q_prev)
                blocked = True
            else:
                self.state = np.clip(ee, self.ws_lo, self.ws_hi)
        reward, terminated = 0.0, False
        if self.task is not None:
            rew, term = check_task_output(self.task(prev[None], self.state[None]), 1)
            reward, terminated = float(rew[0]), bool(term[0])
        self.steps += 1
        truncated = self.steps >= self.max_episode_steps and not terminated
        return (
            self._obs(),
            reward,
            terminated,
            truncated,
            {"state": self.state.copy(), "blocked": blocked},
        )

    def render(self) -> NDArray[np.uint8] | None:
        if self.render_mode != "rgb_array":
            return None
        view = pb.computeViewMatrixFromYawPitchRoll(
            [0.5, 0.0, 0.3], 1.4, 60, -25, 0, 2, physicsClientId=self._client
        )
        proj = pb.computeProjectionMatrixFOV(60, 1.0, 0.05, 5.0, physicsClientId=self._client)
        img = pb.getCameraImage(
            160, 160, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=self._client
        )
        rgba = np.reshape(np.asarray(img[2], dtype=np.uint8), (160, 160, 4))
        out: NDArray[np.uint8] = np.ascontiguousarray(rgba[:, :, :3])
        return out

    def close(self) -> None:
        if getattr(self, "_client", None) is not None:
            with contextlib.suppress(pb.error):  # already disconnected
                pb.disconnect(physicsClientId=self._client)
            self._client = None
