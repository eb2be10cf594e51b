"""``lrprl-video``: one episode of a trained run rendered with each entity coloured by its LRP
relevance, and relevance over time. See conf/video.yaml and lrprl/explain/render.py."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports MuJoCo: headless rendering
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from lrprl.apps import one_line_errors, register
from lrprl.apps.schemas import VideoConfig  # noqa: E402
from lrprl.apps.train import CONF_DIR  # noqa: E402
from lrprl.explain.agents import check_agents  # noqa: E402
from lrprl.runs.checks import check_keys  # noqa: E402
from lrprl.runs.finding import policy_problem  # noqa: E402
from lrprl.runs.run import check_output_dir, plain_config, read_result  # noqa: E402

register()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="video")
def main(cfg) -> None:
    with one_line_errors("lrprl-video", (ValueError, FileNotFoundError)):  # before torch loads
        check_keys(plain_config(cfg), VideoConfig)
        if not cfg.run and not cfg.agent:
            raise ValueError(
                "usage: lrprl-video run=DIR [action=all|<action>] [out=DIR], or agent=<model.zip | package.module:factory> robot=ROBOT"
            )
    if cfg.agent:
        with one_line_errors("lrprl-video", (ValueError, FileNotFoundError)):
            check_agents([cfg.agent], cfg.robot)
            if not cfg.out and not cfg.agent.endswith(".zip"):
                raise ValueError(f"agent={cfg.agent}: give out=DIR for a module's video")
            from lrprl.envs import EnvOptions  # (MuJoCo's model, not torch)

            _check_action(cfg.action, EnvOptions(cfg.robot).graph.action_names)
        source, robot, default_out = cfg.agent, cfg.robot, cfg.agent.removesuffix(".zip") + "-video"
    else:
        source, robot, default_out = cfg.run, None, Path(cfg.run) / "video"
        _check_run(cfg)
    with one_line_errors("lrprl-video", (ValueError, FileNotFoundError)):
        if cfg.gif_every < 1 or (cfg.gif_steps is not None and cfg.gif_steps < 1):
            raise ValueError(f"gif_steps={cfg.gif_steps}, gif_every={cfg.gif_every}: both must be at least 1")
        out = check_output_dir(cfg.out or default_out, "out")
    from lrprl.explain.render import NoRenderer, render_episode
    from lrprl.lrp import make_rule
    from lrprl.runs.checkpoint import CheckpointError

    with one_line_errors("lrprl-video", (ValueError, FileNotFoundError, CheckpointError, NoRenderer)):
        rule = OmegaConf.to_container(cfg.rule, enum_to_str=True)
        rule = make_rule(rule.pop("name"), **rule)
        start = time.perf_counter()
        info = render_episode(
            source, out, cfg.action, cfg.height, cfg.width, cfg.fps, rule, cfg.seed_at.name,
            gif=(cfg.gif_steps, cfg.gif_every), robot=robot,
        )  # fmt: skip
    print(
        f"{info['steps']} steps, return {info['return']:.2f}, coloured by {info['action']} ({time.perf_counter() - start:.1f} s)"
    )
    for f in info["files"]:
        print(f"-> {f}")


def _check_run(cfg) -> None:
    """A trained run that is done and has a policy to load, told before torch loads."""
    with one_line_errors("lrprl-video", (ValueError, FileNotFoundError)):
        result = read_result(cfg.run)
        if result is None:
            raise FileNotFoundError(f"run={cfg.run}: no trained run there (no readable result.json)")
        if result.get("status") != "done":  # as lrprl-explain: a run is shown once it is done
            raise ValueError(
                f"run={cfg.run}: the run is {result.get('status')}, not done; relaunch it to finish it"
            )
        problem = policy_problem(cfg.run)
        if problem:
            raise ValueError(f"run={cfg.run}: {problem}")
        _check_action(cfg.action, result.get("actions") or [])


def _check_action(action: str, actions) -> None:
    if action != "all" and action not in actions:
        raise ValueError(f"unknown action {action!r}; valid: all, {', '.join(actions)}")


if __name__ == "__main__":
    main()
