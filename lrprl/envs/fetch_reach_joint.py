"""FetchReach with joint torques (the paper's FetchReach, not gymnasium-robotics' end-effector task).

The stock ``FetchReach`` drives a mocap body welded to the gripper (4-D end-effector control).
The paper applies torques to the 7 arm joints, so this module rebuilds the Fetch model from the
gymnasium-robotics assets with :class:`mujoco.MjSpec`:

* the ``robot0:mocap`` body and its weld are removed;
* the base slides, torso lift, head and finger joints are removed (the bodies are welded to their
  parents, the base placed where the stock task puts it), so only the arm moves: ``nq = nv = 7``;
* one ``motor`` actuator per arm joint (gear 100, ctrlrange ±0.5) — the authors' settings;
* optional gravity compensation of the arm and everything it carries (``gravity_compensation=True``; default off, as
  the authors).

Task: every episode starts at the authors' tucked arm pose :data:`INITIAL_QPOS` with zero
velocities; 20 substeps of 0.002 s per step, 50 steps per episode (``TimeLimit``), the goal is the
grip position at that pose + U(-0.15, 0.15)^3 (over the table), reward ``r = -‖p_grip - g‖``, ``info["is_success"] = d < 0.05``.
Observation (17): ``[q_j, q̇_j]`` for each arm joint in chain order, then the goal (3).
"""

from __future__ import annotations

import copy
import importlib.util
import os
from functools import cache

import gymnasium as gym
import mujoco
import numpy as np

ARM_JOINTS = (
    "shoulder_pan",
    "shoulder_lift",
    "upperarm_roll",
    "elbow_flex",
    "forearm_roll",
    "wrist_flex",
    "wrist_roll",
)
"""The 7 actuated arm joints, base to end-effector; MuJoCo names are ``robot0:<name>_joint``."""

INITIAL_QPOS = {
    "shoulder_pan": 0.009675803961848417,
    "shoulder_lift": -0.8282310869438312,
    "upperarm_roll": -0.0030562595712368703,
    "elbow_flex": 1.4439797539850172,
    "forearm_roll": 0.0025342393749823184,
    "wrist_flex": 0.9550999960912975,
    "wrist_roll": 0.005960935925724559,
}
"""The start pose of every episode (rad): the stock Fetch "tucked" arm over the table, as the
authors set it (``initial_qpos`` in MehranTaghian/SAC_GCN,
``CustomGymEnvs/changed_envs/FetchReach_v2/fetch/reach.py``). The grip starts at ≈ (1.342, 0.749, 0.535)."""

BASE_OFFSET = (0.405, 0.48, 0.0)  # the stock task's initial robot0:slide0..2
GEAR, CTRL_LIMIT = 100.0, 0.5
N_SUBSTEPS = 20
MAX_EPISODE_STEPS = 50
GOAL_RANGE = 0.15
SUCCESS_DISTANCE = 0.05


def joint_name(joint: str) -> str:
    return f"robot0:{joint}_joint"


def _assets_xml() -> str:
    # located without importing gymnasium_robotics (its import registers ~100 envs and prints notices)
    package = importlib.util.find_spec("gymnasium_robotics").submodule_search_locations[0]
    return os.path.join(package, "envs", "assets", "fetch", "reach.xml")


@cache
def _model_xml(gravity_compensation: bool) -> str:
    """Compiled once per option; returned as XML so each env gets its own MjModel."""
    spec = mujoco.MjSpec.from_file(_assets_xml())
    spec.delete(spec.body("robot0:mocap"))
    for eq in list(spec.equalities):
        spec.delete(eq)
    arm = {joint_name(j) for j in ARM_JOINTS}
    for joint in list(spec.joints):
        if joint.name not in arm:
            spec.delete(joint)
    base = spec.body("robot0:base_link")
    base.pos = np.asarray(base.pos) + np.asarray(BASE_OFFSET)
    for j in ARM_JOINTS:
        act = spec.add_actuator(name=j, target=joint_name(j), trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.gear[0] = GEAR
        act.ctrllimited = True
        act.ctrlrange = [-CTRL_LIMIT, CTRL_LIMIT]
    if gravity_compensation:
        arm = spec.joint(joint_name(ARM_JOINTS[0])).parent
        for body in [arm, *arm.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
            body.gravcomp = 1.0
    spec.compile()
    return spec.to_xml()


def build_model(gravity_compensation: bool = False) -> mujoco.MjModel:
    """The joint-torque Fetch model (see module docstring): a copy of the one compiled model, as
    every env owns its model (blocking locks joints in it) and compiling takes ~30 ms."""
    return copy.deepcopy(_compiled(gravity_compensation))


@cache
def _compiled(gravity_compensation: bool) -> mujoco.MjModel:
    xml = _model_xml(gravity_compensation)
    spec = mujoco.MjSpec.from_string(xml)
    # meshes are referenced relative to the assets folder
    spec.meshdir = os.path.join(os.path.dirname(_assets_xml()), "..", "stls", "fetch")
    spec.texturedir = os.path.join(os.path.dirname(_assets_xml()), "..", "textures")
    return spec.compile()


class FetchReachJointEnv(gym.Env):
    """Reach a 3-D goal with the Fetch arm by applying torques to its 7 joints."""

    metadata = {"render_modes": []}

    def __init__(self, gravity_compensation: bool = False):
        self.model = build_model(gravity_compensation)
        self.data = mujoco.MjData(self.model)
        self.joint_ids = np.array([self.model.joint(joint_name(j)).id for j in ARM_JOINTS])
        self.qpos_adr = self.model.jnt_qposadr[self.joint_ids]
        self.qvel_adr = self.model.jnt_dofadr[self.joint_ids]
        self.grip_site = self.model.site("robot0:grip").id
        # the reset pose as a full qpos vector (the name gymnasium's MujocoEnv uses; blocking locks here)
        self.init_qpos = self.model.qpos0.copy()
        self.init_qpos[self.qpos_adr] = [INITIAL_QPOS[j] for j in ARM_JOINTS]
        self.goal = np.zeros(3)
        n = len(ARM_JOINTS)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2 * n + 3,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (n,), np.float32)

    # observation layout, used by the entity spec (lrprl.envs.entities)
    def qpos_obs_index(self, qpos_adr: int) -> int | None:
        hits = np.flatnonzero(self.qpos_adr == qpos_adr)
        return int(2 * hits[0]) if hits.size else None

    def qvel_obs_index(self, dof_adr: int) -> int | None:
        hits = np.flatnonzero(self.qvel_adr == dof_adr)
        return int(2 * hits[0] + 1) if hits.size else None

    def goal_obs_indices(self) -> list[int]:
        n = 2 * len(ARM_JOINTS)
        return [n, n + 1, n + 2]

    @property
    def grip_position(self) -> np.ndarray:
        return self.data.site_xpos[self.grip_site].copy()

    def _obs(self) -> np.ndarray:
        q, qd = self.data.qpos[self.qpos_adr], self.data.qvel[self.qvel_adr]
        return np.concatenate([np.stack([q, qd], -1).reshape(-1), self.goal])

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)  # zero velocities, controls and warm-start
        self.data.qpos[:] = self.init_qpos
        mujoco.mj_forward(self.model, self.data)
        self.goal = self.grip_position + self.np_random.uniform(-GOAL_RANGE, GOAL_RANGE, 3)
        return self._obs(), self._info()

    def _info(self) -> dict:
        d = float(np.linalg.norm(self.grip_position - self.goal))
        return {"distance": np.float64(d), "is_success": np.bool_(d < SUCCESS_DISTANCE)}

    def step(self, action):
        # the actuators clamp to ctrlrange; the policy's [-1, 1] maps onto it
        self.data.ctrl[:] = np.clip(action, -1.0, 1.0) * CTRL_LIMIT
        mujoco.mj_step(self.model, self.data, nstep=N_SUBSTEPS)
        info = self._info()
        return self._obs(), -float(info["distance"]), False, False, info


gym.register(
    id="lrprl/FetchReachJoint-v0",
    entry_point=FetchReachJointEnv,
    max_episode_steps=MAX_EPISODE_STEPS,
)
