"""Relevance on the robot (lrprl-video): frames coloured by each step's relevance, one frame per
step, a timeline equal to Algorithm 1's per-state relevance."""

import json

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from helpers import assert_png_shows, config, no_renderer, run_app, train_run

from lrprl.envs import EnvOptions, entity_graph, make_env, snapshot
from lrprl.explain.relevance import EXPLAIN_SEED_OFFSET, load_policy
from lrprl.explain.render import COLORMAP, NoRenderer, Painter, colours_at, entity_geoms, rollout, step_values
from lrprl.explain.render_outputs import write_timeline
from lrprl.lrp import LRP, make_rule
from lrprl.lrp.algorithm import algorithm1
from lrprl.runs.mcap_log import read_log


@pytest.fixture(scope="module")
def occluded_run(tmp_path_factory):
    """A short GN run on FetchReachJoint that does not observe wrist_roll."""
    run_dir = tmp_path_factory.mktemp("render") / "run"
    train_run(config("env=fetch_reach", "net=gn", "setting=occlude:wrist_roll"), run_dir)
    return run_dir


def episode(run_dir):
    actor, cfg, _ = load_policy(run_dir)
    env = make_env(EnvOptions.of_config(cfg), seed=cfg["seed"] + EXPLAIN_SEED_OFFSET)
    states, poses = rollout(env, actor)
    return actor, cfg, env, states, poses


def test_each_entitys_pixels_carry_its_relevance_and_an_occluded_one_none(occluded_run):
    from matplotlib import colormaps

    actor, cfg, env, states, poses = episode(occluded_run)
    graph, full = env.entity_graph, entity_graph("fetch_reach")
    assert "wrist_roll" not in graph.entities and "wrist_roll" in full.entities
    r = LRP(actor, graph, make_rule("epsilon"), track_absorbed=False)(states).entities
    values = step_values(r, list(graph.action_names), "all")
    base = snapshot.gym_env(env).unwrapped
    try:
        painter = Painter(base.model, base.data, "fetch_reach", 240, 320)
    except NoRenderer as e:
        no_renderer(str(e))
    geoms = entity_geoms(base.model, graph, full)
    t = int(values.max(1).argmax())  # the step where some entity is at the top of the scale
    colours = colours_at(values[t], list(graph.entities), list(full.entities))
    image = painter.paint(poses[t], colours, geoms).astype(float)
    segment = painter.paint(poses[t], colours, geoms, segmentation=True)
    painter.close()

    def pixels(entity):
        kind, ids = geoms[entity]
        objtype = 5 if kind == "geom" else 6  # mjOBJ_GEOM, mjOBJ_SITE
        mask = np.isin(segment[..., 0], ids) & (segment[..., 1] == objtype)
        return image[mask]

    def direction(rgb):
        rgb = np.asarray(rgb, float)[..., :3]
        return rgb / np.linalg.norm(rgb, axis=-1, keepdims=True)

    cmap = colormaps[COLORMAP]
    seen = {e: pixels(e) for e in graph.entities if len(pixels(e)) >= 10}
    top = max(seen, key=lambda e: values[t][graph.entities.index(e)])
    low = min(seen, key=lambda e: values[t][graph.entities.index(e)])
    assert values[t][graph.entities.index(top)] > values[t][graph.entities.index(low)] + 0.3
    for entity in (top, low):  # each entity's median pixel is nearest to its own value's colour
        shade = direction(np.median(seen[entity], 0))
        own = direction(cmap(values[t][graph.entities.index(entity)]))
        other = direction(cmap(values[t][graph.entities.index(low if entity == top else top)]))
        assert shade @ own > shade @ other, entity
    grey = pixels("wrist_roll")  # occluded: grey, no colour of the scale
    assert len(grey) >= 10 and np.median(grey.max(1) - grey.min(1)) < 12


def test_the_video_has_a_frame_per_step_and_the_timeline_is_algorithm_1s_per_state_relevance(
    occluded_run, tmp_path
):
    out = tmp_path / "video"
    proc = run_app("lrprl-video", f"run={occluded_run}", f"out={out}")
    if proc.returncode == 1 and "cannot render" in proc.stderr:
        no_renderer(proc.stderr.strip().splitlines()[-1])
    assert proc.returncode == 0, proc.stderr[-2000:]
    actor, cfg, env, states, _ = episode(occluded_run)  # the same seeded episode again
    steps = states.shape[0]
    assert len(iio.imread(out / "episode.gif", index=None)) == steps
    assert sum(1 for _ in iio.imiter(out / "episode.mp4")) == steps
    log = read_log(out / "episode.mcap")
    messages = log.topic("/relevance/step")
    graph, info = env.entity_graph, json.loads(log.metadata["episode"]["json"])
    shown = torch.tensor(  # what the log says, in float64: the timeline must plot exactly these
        [[[m[f"{a}:{e}"] for e in graph.entities] for a in graph.action_names] for m in messages],
        dtype=torch.float64,
    )
    assert_png_shows(out / "timeline.png", lambda p: write_timeline(
        shown, [m["reward"] for m in messages], list(graph.entities), list(graph.action_names), p, info), "the timeline")  # fmt: skip
    assert log.complete and [m["step"] for m in messages] == list(range(steps))
    graph = env.entity_graph
    r = LRP(actor, graph, make_rule("epsilon"), track_absorbed=False)(states).entities
    logged = torch.tensor(
        [[[m[f"{a}:{e}"] for e in graph.entities] for a in graph.action_names] for m in messages]
    )
    torch.testing.assert_close(logged, r.float(), rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(logged.mean(0), algorithm1(actor, graph, states).float(), rtol=1e-5, atol=1e-7)
    rewards = [m["reward"] for m in messages]
    assert rewards == pytest.approx(states["next", "reward"].squeeze(-1).tolist())


def test_a_bad_action_or_run_is_one_line(occluded_run, tmp_path):
    for args, message in (
        ([f"run={occluded_run}", "action=tail"], "unknown action 'tail'; valid: all, shoulder_pan"),
        ([f"run={tmp_path}/nowhere"], "no trained run there"),
        ([], "usage: lrprl-video run=DIR"),
        ([f"run={occluded_run}", "gif_every=0"], "gif_steps=None, gif_every=0: both must be at least 1"),
    ):
        proc = run_app("lrprl-video", *args, f"out={tmp_path}/v")
        assert proc.returncode == 1 and message in proc.stderr.strip().splitlines()[-1], proc.stderr
    assert not (tmp_path / "v").exists()


def test_walker2d_renders_too(tmp_path):
    from lrprl.explain.render import render_episode

    run_dir = tmp_path / "walker"
    train_run(config("env=walker2d", "net=gn", "budget.total_frames=200", "budget.eval_every=200"), run_dir)
    try:
        info = render_episode(run_dir, tmp_path / "video", "foot", 120, 160, gif=(7, 3))
    except NoRenderer as e:
        no_renderer(str(e))
    assert info["steps"] >= 7
    video = iio.imread(tmp_path / "video" / "episode.mp4", index=None)
    assert len(video) == info["steps"] and video.shape[1:3] == (120, 160 + 18)  # + the colour bar
    gif = iio.imread(tmp_path / "video" / "episode.gif", index=None)  # steps 1, 4, 7, at the MP4's pace
    assert len(gif) == 3 and iio.immeta(tmp_path / "video" / "episode.gif")["duration"] == 3 * 1000 / 20
    still = iio.imread(tmp_path / "video" / "still.png")
    assert (
        still.shape == (120, 178, 3) and np.abs(still.astype(int) - video[3].astype(int)).mean() < 8
    )  # step 4
    assert len(read_log(tmp_path / "video" / "episode.mcap").topic("/relevance/step")) == info["steps"]
