"""Figures in the paper's layout (matplotlib, Agg backend: files only, no screen)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")  # before pyplot: files only, no screen
import matplotlib.pyplot as plt  # noqa: E402

from lrprl.envs.setting import KINDS  # noqa: E402


def _label(name: str) -> str:
    return name.replace("_", " ")


def save(fig, path, dpi: int = 120):
    """Write ``fig`` to ``path`` and release it from pyplot; the figure is returned, its artists
    (titles, labels, texts and their colours) intact for a reader such as a test."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return fig


def text_colour(im, value: float) -> str:
    """Black or white, whichever reads on the cell that ``im`` (an ``AxesImage``) paints for
    ``value``: by the cell colour's relative luminance (Rec. 709 weights)."""
    r, g, b, _ = im.cmap(im.norm(value))
    return "k" if 0.2126 * r + 0.7152 * g + 0.0722 * b > 0.45 else "w"


def heatmap_figure(heat: np.ndarray, actions: Sequence[str], entities: Sequence[str], path, title: str = ""):
    """Figure 1: actions (rows) × entities (columns), each row normalised by its max."""
    heat = np.asarray(heat)
    fig, ax = plt.subplots(figsize=(1.0 + 0.9 * len(entities), 1.0 + 0.6 * len(actions)))
    im = ax.imshow(heat, cmap="viridis", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(entities)), [_label(e) for e in entities], rotation=45, ha="right")
    ax.set_yticks(range(len(actions)), [_label(a) for a in actions])
    ax.set_xlabel("observation entity")
    ax.set_ylabel("action (joint)")
    for i in range(heat.shape[0]):
        for j in range(heat.shape[1]):
            ax.text(
                j,
                i,
                f"{heat[i, j]:.2f}",
                ha="center",
                va="center",
                color=text_colour(im, heat[i, j]),
                fontsize=8,
            )
    fig.colorbar(im, ax=ax, fraction=0.046)
    ax.set_title(title or "LRP relevance, normalised per action")
    return save(fig, path)


def seed_heatmaps_figure(heats: np.ndarray, seeds, actions, entities, path, title: str = ""):
    """Figure 1 for each seed on its own (``heats`` ``[N, A, C]``, each row normalised by its
    max): one panel a seed on one colour scale, to see which cells of the seed-mean heatmap the
    seeds share."""
    heats = np.asarray(heats)
    cols = min(5, len(heats))
    rows = -(-len(heats) // cols)
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(0.45 * len(entities) * cols + 2.0, 0.35 * len(actions) * rows + 2.2),
        squeeze=False,
        sharex=True,
        sharey=True,
        layout="constrained",
    )
    for k, ax in enumerate(axes.flat):
        if k >= len(heats):
            ax.set_visible(False)
            continue
        im = ax.imshow(heats[k], cmap="viridis", vmin=0, vmax=1, aspect="auto")
        ax.set_title(f"seed {seeds[k]}", fontsize=9)
        ax.set_xticks(range(len(entities)), [_label(e) for e in entities], rotation=90, fontsize=7)
        ax.set_yticks(range(len(actions)), [_label(a) for a in actions], fontsize=7)
    fig.colorbar(im, ax=axes, fraction=0.02)
    fig.suptitle(f"{title}: each seed" if title else "LRP relevance of each seed, normalised per action")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return fig


def bars(ax, names, values, errors=None, title="", ylabel="", color="C0"):
    x = np.arange(len(names))
    ax.bar(x, values, yerr=errors, color=color, capsize=3)
    ax.set_xticks(x, [_label(n) for n in names], rotation=45, ha="right")
    ax.set_title(title)
    ax.set_ylabel(ylabel)


def importance_figure(entities, entity_imp, actions, joint_imp, path, entity_err=None, joint_err=None):
    """Entity importance (observation) and joint importance (action), each normalised by its max."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(4 + 0.5 * (len(entities) + len(actions)), 3.8))
    bars(a, entities, entity_imp, entity_err, "entity importance (observation)", "importance / max")
    bars(b, actions, joint_imp, joint_err, "joint importance (action)", "importance / max", color="C1")
    return save(fig, path)


def importance_over_training_figure(frames, importances: np.ndarray, entities, path):
    """Entity importance (rows of ``importances`` ``[T, C]``) against training frames."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, name in enumerate(entities):
        ax.plot(frames, importances[:, c], marker="o", ms=3, label=_label(name))
    ax.set_xlabel("training frames")
    ax.set_ylabel("entity importance / max")
    ax.set_title("entity importance while learning")
    ax.legend(fontsize=7, ncol=2)
    return save(fig, path)


def net_label(net: dict) -> str:
    """A run's network in a few words: ``GN full 64-64-64, global readout, MLP critic``."""
    if net.get("kind") != "gn":
        return "MLP " + "-".join(map(str, net.get("mlp_hidden", ())))
    words = [f"GN {net.get('gn_block', 'simplified')} " + "-".join(map(str, net.get("gn_hidden", ())))]
    words.append(f"{net.get('gn_readout', 'global')} readout")
    if net.get("gn_identity"):
        words.append("identity")
    if net.get("critic") == "mlp":
        words.append("MLP critic")
    return ", ".join(words)


def learning_curves_figure(runs: list[dict], path, walking: float = 2000.0):
    """Deterministic evaluation return against frames, one line per run (``runs``: dicts with
    ``net``, ``seed`` and ``evals`` ``[{frame, return}]``), coloured by network; ``walking``: the
    return marked as walking."""
    fig, ax = plt.subplots(figsize=(7, 4))
    colours = {}
    for run in runs:
        label = net_label(run["net"])
        colour = colours.setdefault(label, f"C{len(colours)}")
        frames = [e["frame"] for e in run["evals"]]
        ax.plot(frames, [e["return"] for e in run["evals"]], marker="o", ms=3, color=colour,
                label=f"{label}, seed {run['seed']}")  # fmt: skip
    ax.axhline(walking, color="0.5", ls="--", lw=1)
    ax.set_xlabel("training frames")
    ax.set_ylabel("evaluation return")
    ax.set_title("Walker2d: deterministic evaluation while training")
    ax.legend(fontsize=7)
    return save(fig, path)


def p_values(ax, p: np.ndarray, labels: Sequence[str], title: str, alpha: float = 0.05) -> None:
    """A pairwise p-value matrix, each cell written out, ``*`` where p ≤ ``alpha``."""
    im = ax.imshow(p, vmin=0, vmax=1, cmap="magma_r")
    ticks = [_label(n) for n in labels]
    ax.set_xticks(range(len(labels)), ticks, rotation=45, ha="right")
    ax.set_yticks(range(len(labels)), ticks)
    for i in range(len(labels)):
        for j in range(len(labels)):
            if i != j and not np.isnan(p[i, j]):
                text = f"{p[i, j]:.2f}" + ("*" if p[i, j] <= alpha else "")
                ax.text(j, i, text, ha="center", va="center", fontsize=7, color=text_colour(im, p[i, j]))
    ax.set_title(title)
    ax.figure.colorbar(im, ax=ax, fraction=0.046)


def evaluation_figure(summary: dict, relevance: dict | None, path: Path, title: str):
    """Figures 2/3: rows = entities (occlusion), joints (blocking); columns = LRP importance,
    normalised final performance with 95 % CI, the adjusted p-value matrix (p ≤ α marked)."""
    rows = [k for k in KINDS if k in summary["tests"]]
    if not rows:
        return None
    fig, axes = plt.subplots(len(rows), 3, figsize=(16, 4.6 * len(rows)), squeeze=False)
    for ax_row, kind in zip(axes, rows):
        names = summary["tests"][kind]["settings"]
        items = [n.partition(":")[2] or "standard" for n in names]
        imp_ax, perf_ax, p_ax = ax_row
        ablation = KINDS[kind]
        if relevance is not None:
            bars(
                imp_ax,
                relevance[ablation.recorded],
                relevance[ablation.importance],
                title=f"LRP {ablation.target} importance",
                ylabel="importance / max",
            )
        else:
            imp_ax.text(0.5, 0.5, "no relevance.json given", ha="center", va="center")
            imp_ax.set_axis_off()
        s = [summary["settings"][n] for n in names]
        values = np.array([x["normalised"] for x in s])
        err = np.array([[v - x["normalised_ci"][0], x["normalised_ci"][1] - v] for v, x in zip(values, s)]).T
        err = np.nan_to_num(np.abs(err))
        bars(
            perf_ax,
            items,
            values,
            err,
            f"final performance after {ablation.label}",
            "relative to standard",
            color="C2",
        )
        test = summary["tests"][kind]
        alpha = summary.get("alpha", 0.05)
        p_title = f"p-values ({summary['method']}, {test['correction']}-adjusted); * adjusted p ≤ {alpha}"
        p_values(p_ax, np.array(test["p_adjusted"], dtype=float), items, p_title, alpha)
    fig.suptitle(title)
    return save(fig, path, dpi=110)
