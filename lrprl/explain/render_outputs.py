"""The files of a rendered episode (:mod:`lrprl.explain.render`): the annotated video (MP4 and GIF), the
relevance timeline figure and its MCAP log."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lrprl.analysis.figures import plt, save
from lrprl.runs.mcap_log import McapWriter

STEP_TOPIC = "/relevance/step"
BAR = 18  # the colour bar's width in pixels


def annotate(image: np.ndarray, text: str, cmap_name: str) -> np.ndarray:
    """``image`` with ``text`` on a band at the top and the colour bar (0 … 1) on the right."""
    from matplotlib import colormaps
    from PIL import Image, ImageDraw

    h, w, _ = image.shape
    ramp = (np.array([colormaps[cmap_name](1 - y / (h - 1)) for y in range(h)])[:, :3] * 255).astype(np.uint8)
    canvas = np.concatenate([image, np.repeat(ramp[:, None], BAR, 1)], 1)
    picture = Image.fromarray(canvas)
    draw = ImageDraw.Draw(picture)
    draw.rectangle([0, 0, w, 14], fill=(0, 0, 0))
    draw.text((3, 2), text, fill=(255, 255, 255))
    draw.text((w + 2, 2), "1", fill=(0, 0, 0))
    draw.text((w + 2, h - 12), "0", fill=(255, 255, 255))
    return np.asarray(picture)


def write_videos(
    images, values, rewards, entities, out: Path, fps: int, cmap_name: str, gif_steps=None, gif_every=1
) -> list[Path]:
    """``episode.mp4``: one frame per step, annotated; ``episode.gif``: the same frames of the
    first ``gif_steps`` steps (all where None), every ``gif_every``-th, at the MP4's pace;
    ``still.png``: the GIF's middle frame."""
    import imageio.v3 as iio

    returns = np.cumsum(rewards)
    frames = [
        annotate(
            img,
            f"step {t + 1}/{len(images)}  return {returns[t]:.2f}  top: {entities[int(np.argmax(v))]}",
            cmap_name,
        )
        for t, (img, v) in enumerate(zip(images, values))
    ]
    mp4, gif, still = out / "episode.mp4", out / "episode.gif", out / "still.png"
    iio.imwrite(mp4, np.stack(frames), fps=fps, codec="libx264", macro_block_size=1)
    shown = frames[:gif_steps:gif_every]
    iio.imwrite(gif, np.stack(shown), duration=1000 * gif_every / fps, loop=0)
    iio.imwrite(still, shown[len(shown) // 2])
    return [mp4, gif, still]


def write_timeline(r, rewards, entities, actions, path: Path, info: dict) -> Path:
    """One panel for the total ``Σ_i |R_t[i, c]|`` and one per action ``|R_t[i, c]|``, a line per
    entity, and the reward below."""
    total = r.abs().sum(1).numpy()
    panels = [("all actions", total), *((a, r[:, i].abs().numpy()) for i, a in enumerate(actions))]
    fig, axes = plt.subplots(len(panels) + 1, 1, figsize=(9, 1.6 * (len(panels) + 1)), sharex=True)
    steps = np.arange(1, len(rewards) + 1)
    for ax, (name, v) in zip(axes, panels):
        for c, e in enumerate(entities):
            ax.plot(steps, v[:, c], label=e.replace("_", " "), lw=1.2)
        ax.set_ylabel(f"|R| {name}", fontsize=7)
    axes[0].legend(fontsize=6, ncol=min(4, len(entities)), loc="upper right")
    axes[-1].plot(steps, rewards, color="k")
    axes[-1].set_ylabel("reward", fontsize=7)
    axes[-1].set_xlabel("step")
    fig.suptitle(f"relevance over one episode: {info['run_dir']} (return {info['return']:.2f})", fontsize=9)
    save(fig, path, dpi=100)
    return path


def write_log(r, rewards, entities, actions, path: Path, info: dict) -> Path:
    """``/relevance/step``: per step its reward, every entity's total and each action's values
    (``<action>:<entity>``), flat numbers a Foxglove plot panel reads."""
    import json

    total = r.abs().sum(1).numpy()
    with McapWriter(path, {"episode": {"json": json.dumps(info)}}) as log:
        for t in range(len(rewards)):
            message = {"step": t, "reward": float(rewards[t])}
            message |= {e: float(total[t, c]) for c, e in enumerate(entities)}
            message |= {
                f"{a}:{e}": float(r[t, i, c]) for i, a in enumerate(actions) for c, e in enumerate(entities)
            }
            log.log(STEP_TOPIC, message, log_time_ns=t * 1_000_000)
    return path
