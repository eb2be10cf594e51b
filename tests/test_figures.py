"""The figures, read back from their matplotlib objects: titles, labels, the numbers written in
the cells, and that every cell's text can be read on its colour (black on dark cells, white on
light ones, was the bug this guards against)."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from lrprl.analysis.collect import collect
from lrprl.analysis.figures import evaluation_figure, heatmap_figure, seed_heatmaps_figure
from lrprl.analysis.report import summarise
from lrprl.lrp import heatmap

pytestmark = pytest.mark.fast
RECIPE = Path(__file__).resolve().parents[1] / "docs/results/fetch_reach_recipe"


def luminance(colour) -> float:
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(colour)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def cell_texts(ax):
    """``(text, value painted under it, contrast)`` for each text written on ``ax``'s image."""
    (im,) = ax.images
    cells = np.asarray(im.get_array())
    out = []
    for t in ax.texts:
        x, y = t.get_position()
        value = cells[round(y), round(x)]
        under = luminance(im.cmap(im.norm(value)))
        out.append((t.get_text(), value, abs(luminance(t.get_color()) - under)))
    return out


def test_the_heatmap_writes_each_cell_readably_under_its_title_and_labels(tmp_path):
    rel = json.loads((RECIPE / "gn_explained" / "relevance.json").read_text())
    heat = np.asarray(rel["heatmap"])
    fig = heatmap_figure(heat, rel["actions"], rel["entities"], tmp_path / "h.png", "GN agents")
    (ax, _colorbar) = fig.axes
    assert ax.get_title() == "GN agents"
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("observation entity", "action (joint)")
    assert [t.get_text() for t in ax.get_xticklabels()] == [e.replace("_", " ") for e in rel["entities"]]
    texts = cell_texts(ax)
    assert len(texts) == heat.size
    assert [float(t) for t, _, _ in texts] == pytest.approx(heat.ravel(), abs=0.005)
    assert min(c for _, _, c in texts) > 0.4, "a cell's text is hard to read on its colour"
    assert (tmp_path / "h.png").is_file()


def test_the_evaluation_figure_keeps_its_title_and_writes_readable_p_values(tmp_path):
    rows = [r for r in collect([RECIPE / "runs"]) if r.get("net") == "mlp"]
    summary = summarise(rows)
    rel = json.loads((RECIPE / "gn_explained" / "relevance.json").read_text())
    fig = evaluation_figure(summary, rel, tmp_path / "e.png", "fetch_reach (MLP agents)")
    assert fig._suptitle.get_text() == "fetch_reach (MLP agents)"  # not a panel's title
    titles = [ax.get_title() for ax in fig.axes]
    assert "LRP entity importance" in titles and "LRP joint importance" in titles
    assert "final performance after occlusion" in titles
    p_axes = [ax for ax in fig.axes if ax.get_title().startswith("p-values (welch, holm-adjusted)")]
    assert len(p_axes) == 2  # occlusion and blocking
    for ax, kind in zip(p_axes, ("occlude", "block")):
        p = np.asarray(summary["tests"][kind]["p_adjusted"], dtype=float)
        texts = cell_texts(ax)
        assert len(texts) == np.count_nonzero(~np.isnan(p) & ~np.eye(len(p), dtype=bool))
        assert max(v for _, v, _ in texts) > 0.9  # cells near 1 (the darkest) are among them
        assert min(c for _, _, c in texts) > 0.4, "a p-value is hard to read on its cell"
        starred = [t for t, v, _ in texts if t.endswith("*")]
        assert len(starred) == np.count_nonzero(p[~np.eye(len(p), dtype=bool)] <= summary["alpha"])


def test_the_per_seed_heatmaps_paint_each_seeds_own_matrix_under_its_seed(tmp_path):
    rel = json.loads((RECIPE / "gn_explained" / "relevance.json").read_text())
    heats = np.stack([heatmap(torch.tensor(r["relevance"])).numpy() for r in rel["per_run"]])
    seeds = [r["seed"] for r in rel["per_run"]]
    fig = seed_heatmaps_figure(heats, seeds, rel["actions"], rel["entities"], tmp_path / "s.png", "GN")
    panels = [ax for ax in fig.axes if ax.images and ax.get_visible()]
    assert [ax.get_title() for ax in panels] == [f"seed {s}" for s in seeds]
    for ax, heat in zip(panels, heats):
        np.testing.assert_array_equal(np.asarray(ax.images[0].get_array()), heat)
        assert ax.images[0].get_clim() == (0, 1)  # one colour scale for every seed
    assert fig._suptitle.get_text() == "GN: each seed"
    assert not np.allclose(heats[0], heats[1])  # the seeds differ: the panels are not one image
    assert (tmp_path / "s.png").is_file()


def test_learning_curves_show_each_runs_evaluations_labelled_by_its_network(tmp_path):
    from lrprl.analysis.figures import learning_curves_figure

    gn = {"kind": "gn", "gn_block": "full", "gn_hidden": [64, 64, 64], "gn_readout": "joint", "critic": "mlp"}
    runs = [
        {
            "net": gn,
            "seed": 0,
            "evals": [{"frame": 10_000, "return": 250.0}, {"frame": 20_000, "return": 900.0}],
        },
        {
            "net": {"kind": "mlp", "mlp_hidden": [256, 256]},
            "seed": 2,
            "evals": [{"frame": 10_000, "return": 300.0}],
        },
    ]
    fig = learning_curves_figure(runs, tmp_path / "curves.png")
    ax = fig.axes[0]
    lines = [line for line in ax.get_lines() if line.get_label().startswith(("GN", "MLP"))]
    assert [line.get_label() for line in lines] == [
        "GN full 64-64-64, joint readout, MLP critic, seed 0",
        "MLP 256-256, seed 2",
    ]
    assert list(lines[0].get_ydata()) == [250.0, 900.0] and list(lines[0].get_xdata()) == [10_000, 20_000]
    assert lines[0].get_color() != lines[1].get_color()
    assert any(list(line.get_ydata()) == [2000.0, 2000.0] for line in ax.get_lines())  # the walking mark
