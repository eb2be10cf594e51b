"""Relevance on the robot: one episode of a trained run, rendered with each entity coloured by
its relevance at that step, and relevance over time.

For a trained run: one episode of the deterministic policy ``a = tanh(μ(s))`` in the run's own
environment (ablations included), every visited state explained by the LRP engine — the
per-state relevance ``R_t[i, c]`` Algorithm 1 averages — and each step's robot pose rendered
with entity c's geoms (the body its joint moves; the goal's site) coloured by

    v_t,c = |R_t[i, c]| (one action i)   or   Σ_i |R_t[i, c]| (``action="all"``),

divided by its maximum over the episode, on one fixed colour map (``plasma``: 0 dark purple, 1
yellow); an occluded entity, which the policy never sees, is grey. Outputs: ``episode.mp4`` and
``episode.gif`` (the step, the return so far and the top entity written on each frame, a colour
bar), ``timeline.png`` (one line per entity, the total and per action, with the reward) and
``episode.mcap`` (``/relevance/step``: per step the reward and every entity's value, for a
Foxglove plot panel).

Rendering is headless: MuJoCo's EGL backend (Mesa's software rasteriser where there is no GPU),
``MUJOCO_GL=egl`` set here before MuJoCo is imported unless the user set another backend.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torchrl.envs.utils import ExplorationType, set_exploration_type  # noqa: E402

from lrprl.envs import EnvOptions, make_env, robot_spec, snapshot  # noqa: E402
from lrprl.explain.relevance import EXPLAIN_SEED_OFFSET, load_policy  # noqa: E402
from lrprl.lrp import LRP, make_rule  # noqa: E402

COLORMAP = "plasma"
GREY = (0.55, 0.55, 0.55, 1.0)
GOAL_SITE = "target0"


class NoRenderer(RuntimeError):
    """No OpenGL backend could render here (the message says which and why)."""


def entity_geoms(model, graph, full_graph) -> dict[str, tuple[str, list[int]]]:
    """Each entity of ``full_graph`` → ``("geom", ids)`` of the bodies its link moves (the link's
    body and the bodies fixed to it), or ``("site", [id])`` for the goal."""
    import mujoco

    entity_of = dict(zip(full_graph.edge_bodies, full_graph.edge_entities))

    def link_entity(body: int) -> str | None:
        while body > 0 and body not in entity_of:
            body = int(model.body_parentid[body])
        return entity_of.get(body)

    out = {e: ("geom", []) for e in full_graph.edge_entities}
    for g in range(model.ngeom):
        if (entity := link_entity(int(model.geom_bodyid[g]))) is not None:
            out[entity][1].append(g)
    if "goal" in full_graph.entities:
        out["goal"] = ("site", [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, GOAL_SITE)])
    return out


def step_values(r: torch.Tensor, actions: list[str], action: str) -> np.ndarray:
    """``v_t,c`` (module docstring) from ``r`` ``[T, h, C]``, scaled to [0, 1] over the episode."""
    if action == "all":
        v = r.abs().sum(1)
    elif action in actions:
        v = r[:, actions.index(action)].abs()
    else:
        raise ValueError(f"unknown action {action!r}; valid: all, {', '.join(actions)}")
    top = v.max()
    return (v / top if top > 0 else v).numpy()


def rollout(env, actor):
    """One deterministic episode: ``(states [T], poses)``; ``poses[t]`` is what MuJoCo needs to
    draw state t (``qpos``, ``qvel``, the goal)."""
    base = snapshot.gym_env(env).unwrapped

    def pose():
        return base.data.qpos.copy(), base.data.qvel.copy(), np.array(getattr(base, "goal", ()), float)

    poses = []
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        td = env.reset()
        poses.append(pose())
        states = env.rollout(
            10**6, actor, tensordict=td, auto_reset=False, break_when_any_done=True,
            callback=lambda *_: poses.append(pose()),
        )  # fmt: skip
    return states, poses[: states.shape[0]]


class Painter:
    """Draws poses of one model with entity colours (module docstring)."""

    def __init__(self, model, data, robot: str, height: int, width: int):
        import mujoco

        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # no usable GL context
            raise NoRenderer(
                f"MuJoCo cannot render with MUJOCO_GL={os.environ.get('MUJOCO_GL')} ({type(e).__name__}: {e}); "
                "install Mesa's EGL (Debian: libegl-mesa0 libgl1-mesa-dri) or set MUJOCO_GL=osmesa with libosmesa6"
            ) from None
        self.model, self.data, self.mujoco = model, data, mujoco
        self.camera = mujoco.MjvCamera()
        lookat, self.camera.distance, self.camera.azimuth, self.camera.elevation = robot_spec(robot).camera
        self.track = lookat is None
        if lookat is not None:
            self.camera.lookat[:] = lookat
        self.geom_rgba, self.site_rgba = model.geom_rgba.copy(), model.site_rgba.copy()

    def paint(self, pose, colours: dict, geoms: dict, segmentation: bool = False) -> np.ndarray:
        """The image ``[H, W, 3]`` (or the segmentation ``[H, W, 2]``) of ``pose``."""
        m, d = self.model, self.data
        qpos, qvel, goal = pose
        d.qpos[:], d.qvel[:] = qpos, qvel
        self.mujoco.mj_forward(m, d)
        m.geom_rgba[:], m.site_rgba[:] = self.geom_rgba, self.site_rgba
        for entity, (kind, ids) in geoms.items():
            (m.geom_rgba if kind == "geom" else m.site_rgba)[ids] = colours[entity]
        if goal.size and "goal" in geoms:
            site = geoms["goal"][1][0]
            m.site_pos[site] = goal - d.xpos[m.site_bodyid[site]]
            self.mujoco.mj_forward(m, d)
        if self.track:
            self.camera.lookat[:] = d.xpos[1]
        self.renderer.update_scene(d, self.camera)
        if segmentation:
            self.renderer.enable_segmentation_rendering()
            try:
                return self.renderer.render().copy()
            finally:
                self.renderer.disable_segmentation_rendering()
        return self.renderer.render().copy()

    def close(self) -> None:
        self.model.geom_rgba[:], self.model.site_rgba[:] = self.geom_rgba, self.site_rgba
        self.renderer.close()


def colours_at(values: np.ndarray, observed: list[str], everyone: list[str]) -> dict[str, tuple]:
    """Each entity's RGBA at one step: its value on the colour map, grey where it is occluded."""
    from matplotlib import colormaps

    cmap = colormaps[COLORMAP]
    out = {e: GREY for e in everyone}
    out.update({e: tuple(cmap(float(v))) for e, v in zip(observed, values)})
    return out


def paint_episode(env, robot: str, full, poses, values, height: int, width: int) -> list[np.ndarray]:
    """Each pose drawn with its step's entity colours (:func:`colours_at`)."""
    graph, base = env.entity_graph, snapshot.gym_env(env).unwrapped
    painter = Painter(base.model, base.data, robot, height, width)
    geoms = entity_geoms(base.model, graph, full)
    try:
        return [
            painter.paint(p, colours_at(v, list(graph.entities), list(full.entities)), geoms)
            for p, v in zip(poses, values)
        ]
    finally:
        painter.close()


def render_episode(
    run_dir,
    out,
    action: str = "all",
    height: int = 240,
    width: int = 320,
    fps: int = 20,
    rule=None,
    seed_at: str = "mean",
    gif: tuple[int | None, int] = (None, 1),
    robot: str | None = None,
) -> dict:
    """The episode's video, timeline and log in ``out`` (module docstring): what was written.
    ``run_dir`` is a trained run's directory or, with ``robot``, an agent trained elsewhere
    (:mod:`lrprl.explain.agents`: an SB3 zip or ``package.module:factory``)."""
    from lrprl.explain.agents import load_agent
    from lrprl.explain.render_outputs import write_log, write_timeline, write_videos

    if robot is None:
        actor, config, frames = load_policy(Path(run_dir))
    else:
        (actor, config, _), frames = load_agent(str(run_dir), robot), None
    options = EnvOptions.of_config(config)
    env, full = make_env(options, seed=config["seed"] + EXPLAIN_SEED_OFFSET), options.graph
    graph = env.entity_graph
    if action != "all" and action not in graph.action_names:
        raise ValueError(f"unknown action {action!r}; valid: all, {', '.join(graph.action_names)}")
    states, poses = rollout(env, actor)
    r = LRP(actor, graph, rule or make_rule("epsilon"), track_absorbed=False, seed_at=seed_at)(
        states
    ).entities
    values = step_values(r, list(graph.action_names), action)
    images = paint_episode(env, config["env"]["name"], full, poses, values, height, width)
    rewards = states["next", "reward"].squeeze(-1).numpy()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    info = {"run_dir": str(run_dir), "frames": frames, "steps": len(images), "return": float(rewards.sum()),
            "action": action}  # fmt: skip
    names = (list(graph.entities), list(graph.action_names))
    files = write_videos(images, values, rewards, names[0], out, fps, COLORMAP, *gif)
    for write, name in ((write_timeline, "timeline.png"), (write_log, "episode.mcap")):
        files.append(write(r, rewards, *names, out / name, info))
    env.close()
    return info | {"files": [str(f) for f in files]}
