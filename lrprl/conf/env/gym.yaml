# Any gymnasium MuJoCo env, by id: env=gym env.name=<id> ("module:Env-v0" imports module first,
# so a robot of your own package needs no change to lrprl). Its entity graph is derived from the
# model: one entity per body its joints move, the simulator's qpos and qvel as the observation
# where the env's own observation has no known layout (docs/robots.md).
name: gym   # replace with the env's id: env.name=<id>
max_episode_steps: null
gravity_compensation: false
include_rootx: false
