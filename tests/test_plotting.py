"""Figures: identical paths share one legend entry, markers and the prior are labelled, the CI bands."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory
from dpp.plotting import P_TRUE_LABEL, group_identical, paths_figure, plot_paths

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def problem():
    return Problem(GridMap.from_string(".....\n.....\n....."), (0, 1), [(4, 1), (4, 0)], true_goal=0)


def _walk(*cells):
    return Trajectory.from_cells(list(cells))


def test_group_identical_keeps_first_appearance_order():
    a, b = _walk((0, 1), (1, 1)), _walk((0, 1), (1, 0))
    groups = group_identical({"x": a, "y": b, "z": _walk((0, 1), (1, 1)), "w": b})
    assert groups == [["x", "z"], ["y", "w"]]
    assert group_identical({"p": np.array([0.5, 1.0]), "q": np.array([0.5, 1.0, 1.0])}) == [["p"], ["q"]]


def test_paths_figure_legend_names_markers_prior_and_identical_paths(problem):
    import matplotlib.pyplot as plt

    straight = _walk((0, 1), (1, 1), (2, 1), (3, 1), (4, 1))
    bend = _walk((0, 1), (1, 0), (2, 0), (3, 1), (4, 1))
    paths = {"honest": straight, "ds2": bend, "ds3": bend, "ds4": _walk(*bend.cells.tolist())}
    curves = {"honest": np.linspace(0.5, 1, 5), "ds2": np.full(5, 0.4), "ds3": np.full(5, 0.4), "ds4": np.full(5, 0.4)}
    fig = paths_figure(problem.grid, problem.goals, 0, problem.start, paths, curves, title="t")
    try:
        labels = [t.get_text() for t in fig.legends[0].get_texts()]
        assert labels.count("ds2 = ds3 = ds4 (identical paths)") == 1  # one entry for both panels
        assert "honest" in labels and "ds2" not in labels
        assert {"start", "true goal G*", "other candidate goals", "uniform prior 1/2 = 0.50"} <= set(labels)
        assert fig.get_layout_engine().__class__.__name__ == "ConstrainedLayoutEngine"
        assert fig.axes[1].get_ylabel() == P_TRUE_LABEL
        # one path line per group on the map
        assert len(fig.axes[0].get_lines()) == 2
    finally:
        plt.close(fig)


def test_single_path_colour_bar_lies_under_the_map(tmp_path, problem):
    import matplotlib.pyplot as plt

    walk = _walk((0, 1), (1, 1), (2, 1), (3, 1), (4, 1))
    fig = paths_figure(problem.grid, problem.goals, 0, problem.start, {"am": walk}, {"am": np.linspace(0.5, 1, 5)})
    try:
        cbar = fig.axes[-1]
        assert cbar.get_xlabel().startswith("path colour") and cbar.get_ylabel() == ""  # horizontal
        assert cbar.get_xlabel() != fig.axes[1].get_ylabel()
    finally:
        plt.close(fig)
    png = tmp_path / "p.png"
    plot_paths(png, problem.grid, problem.goals, 0, problem.start, {"am": walk}, {"am": np.linspace(0.5, 1, 5)})
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_repeated_figures_use_a_student_t_interval_of_the_mean():
    from dpp.game import figures as mod

    # two seeds 0 and 2: sd = √2, sd / √2 = 1, t(0.975, 1) = 12.7062
    assert float(mod.ci_half_width(np.array([0.0, 2.0]))) == pytest.approx(12.7062, abs=1e-4)
    # five seeds: t(0.975, 4) = 2.7764
    v = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    assert float(mod.ci_half_width(v)) == pytest.approx(2.7764 * np.std(v, ddof=1) / np.sqrt(5), abs=1e-4)
    mean, lo, hi = mod.band(np.array([[0.0, 1.0], [2.0, 1.0]]))
    assert mean.tolist() == [1.0, 1.0] and hi[1] == lo[1] == 1.0
    assert mod.ci_half_width(np.array([3.0])) == 0.0
    assert "95 % CI over 5 seeds" in mod.ci_title(5)
    assert mod.ci_title(8, "run") == "mean ± 95 % CI over 8 runs (Student t)"
    # the example script draws with the shared code (one implementation)
    spec = importlib.util.spec_from_file_location("rdpp_compare", ROOT / "examples" / "rdpp_compare.py")
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    assert ex.figures is mod and not hasattr(ex, "_ci_half_width")


def test_paths_sharing_cells_are_drawn_side_by_side_on_a_map_with_coordinates(problem):
    """Routes that agree near the start used to hide each other (honest and DEAM under AM): each path is
    drawn shifted by its own fraction of a cell, and the map carries cell coordinates."""
    import matplotlib.pyplot as plt

    from dpp.plotting import MAX_PATH_OFFSET, path_offsets

    shared = _walk((0, 1), (1, 1), (2, 1), (3, 1), (4, 1))
    other = _walk((0, 1), (1, 1), (2, 1), (3, 0), (4, 1))
    third = _walk((0, 1), (1, 0), (2, 0), (3, 0), (4, 1))
    fig = paths_figure(problem.grid, problem.goals, 0, problem.start, {"honest": shared, "deam": other, "am": third},
                       {"honest": np.ones(5), "deam": np.ones(5), "am": np.ones(5)})
    try:
        lines = fig.axes[0].get_lines()
        starts = {tuple(np.round(np.c_[ln.get_xdata(), ln.get_ydata()][0], 6)) for ln in lines}
        assert len(lines) == 3 and len(starts) == 3  # the same first cell, three visible lines
        for ln, walk, shift in zip(lines, (shared, other, third), path_offsets(3)):
            drawn = np.c_[ln.get_xdata(), ln.get_ydata()]
            assert np.allclose(drawn - walk.cells, np.array([shift, -shift]) / np.sqrt(2))
        assert abs(path_offsets(3)).max() == MAX_PATH_OFFSET and path_offsets(1).tolist() == [0.0]
        ax = fig.axes[0]
        assert len(ax.get_xticks()) > 1 and ax.get_xlabel() == "x (column)" and ax.get_ylabel() == "y (row)"
    finally:
        plt.close(fig)
