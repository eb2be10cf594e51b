"""A robot of the user's own, as the tests meet it: a gymnasium MuJoCo env in a module lrprl does
not know, given to lrprl by id (``env=gym env.name=lrprl_test_robots:Crawler-v0`` with this
folder on ``PYTHONPATH``). Its observation has a layout lrprl cannot know (the torso's height and
pitch, the legs' angles as sines and cosines), so lrprl observes the simulator's state instead.
``Jointless-v0`` (no joints) and ``Unactuated-v0`` (no actuators) are the robots it refuses."""

import os
import tempfile

import gymnasium as gym
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

HERE = os.path.dirname(os.path.abspath(__file__))


class Crawler(MujocoEnv):
    """Walk forward (``r = ẋ_torso − 0.1 ‖a‖²``), 100 steps an episode."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 25}

    def __init__(self, xml_file: str = os.path.join(HERE, "crawler.xml"), **kwargs):
        space = gym.spaces.Box(-np.inf, np.inf, (12,), np.float64)
        MujocoEnv.__init__(self, xml_file, frame_skip=4, observation_space=space, **kwargs)

    def _get_obs(self):
        q, qd = self.data.qpos, self.data.qvel
        return np.concatenate([[q[1], q[2]], np.sin(q[3:]), np.cos(q[3:]), [qd[0], qd[1]]])

    def step(self, action):
        x = self.data.qpos[0]
        self.do_simulation(action, self.frame_skip)
        reward = (self.data.qpos[0] - x) / self.dt - 0.1 * float(np.square(action).sum())
        return self._get_obs(), reward, False, False, {}

    def reset_model(self):
        noise = self.np_random.uniform(-0.05, 0.05, self.model.nq)
        self.set_state(self.init_qpos + noise, self.init_qvel)
        return self._get_obs()


BARE = """<mujoco><worldbody><body name="box" pos="0 0 1">{joint}<geom type="box" size=".1 .1 .1"/>
</body></worldbody>{actuator}</mujoco>"""


class Bare(MujocoEnv):
    """A box, with or without a hinge and a motor (what lrprl must refuse, with a reason)."""

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 500}

    def __init__(self, joint: bool, actuator: bool, **kwargs):
        path = os.path.join(tempfile.gettempdir(), f"lrprl_bare_{int(joint)}{int(actuator)}.xml")
        if not os.path.exists(path):
            with open(path, "w") as f:
                f.write(
                    BARE.format(
                        joint='<joint name="hinge" type="hinge"/>' if joint else "",
                        actuator='<actuator><motor joint="hinge"/></actuator>' if actuator else "",
                    )
                )
        space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float64)
        MujocoEnv.__init__(self, path, frame_skip=1, observation_space=space, **kwargs)

    def _get_obs(self):
        return np.zeros(1)

    def step(self, action):
        return self._get_obs(), 0.0, False, False, {}

    def reset_model(self):
        return self._get_obs()


gym.register("Crawler-v0", entry_point=Crawler, max_episode_steps=100)
gym.register("Jointless-v0", entry_point=Bare, kwargs={"joint": False, "actuator": False})
gym.register("Unactuated-v0", entry_point=Bare, kwargs={"joint": True, "actuator": False})
