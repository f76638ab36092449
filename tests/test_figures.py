"""The repeated game's figures: the waypoint encoding and the visit shares against hand computations,
the seeded t-SNE, and every figure's labels, bands and legend titles."""

from __future__ import annotations

import numpy as np
import pytest

from dpp import GridMap, Problem, Trajectory
from dpp.game import figures as F
from dpp.game import path_figures as PF
from dpp.metrics import path_spread, path_waypoints


def _walk(*cells):
    return Trajectory.from_cells(list(cells))


def test_waypoints_are_uniform_along_the_length():
    # an L: 2 straight moves right, 2 down (length 4); 5 waypoints every unit of length
    w = path_waypoints(_walk((0, 0), (1, 0), (2, 0), (2, 1), (2, 2)), k=5)
    assert w.tolist() == [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2]]
    # 3 waypoints on it: the start, the corner (half the length), the end
    assert path_waypoints(_walk((0, 0), (1, 0), (2, 0), (2, 1), (2, 2)), k=3).tolist() == [[0, 0], [2, 0], [2, 2]]
    # a diagonal step is √2 long: on (0,0) -> (1,1) -> (2,1), total 1 + √2, the middle waypoint is on the diagonal
    w = path_waypoints(_walk((0, 0), (1, 1), (2, 1)), k=3)
    half = (1 + np.sqrt(2)) / 2
    assert w[1] == pytest.approx([half / np.sqrt(2), half / np.sqrt(2)])
    # normalised by (width - 1, height - 1); a path that never moves
    assert path_waypoints(_walk((2, 4)), k=4, shape=(5, 9)).tolist() == [[0.5, 0.5]] * 4
    assert path_waypoints(np.array([[0, 0], [4, 0]]), 2, shape=(5, 3)).tolist() == [[0, 0], [1, 0]]
    with pytest.raises(ValueError, match="k must be"):
        path_waypoints(_walk((0, 0)), k=1)


def test_path_spread_against_hand_cases_and_scipy():
    # three parallel straight paths 1 apart: pair distances 1, 1, 2
    rows = [[(0, y), (4, y)] for y in range(3)]
    assert path_spread(rows, k=3) == pytest.approx(4 / 3)
    assert path_spread([_walk((0, 0), (1, 0), (2, 1))] * 5) == 0.0  # one route repeated: no spread
    # normalised units: the same paths on a 5 x 11 map (height - 1 = 10)
    assert path_spread(rows, k=3, shape=(5, 11)) == pytest.approx(4 / 30)
    # random walks against scipy: the Euclidean distance of flattened waypoints is sqrt(k) x the RMS distance
    from scipy.spatial.distance import pdist

    rng = np.random.default_rng(0)
    walks = [np.cumsum(rng.integers(-1, 2, size=(int(rng.integers(2, 30)), 2)), axis=0) for _ in range(12)]
    k = 9
    flat = np.stack([path_waypoints(w, k, (40, 40)).ravel() for w in walks])
    assert path_spread(walks, k, (40, 40)) == pytest.approx(pdist(flat).mean() / np.sqrt(k), rel=1e-12)
    with pytest.raises(ValueError, match="at least two"):
        path_spread(rows[:1])


def test_visit_shares_count_a_cell_once_per_path():
    a = _walk((0, 0), (1, 0), (0, 0))  # revisits (0, 0)
    b = _walk((0, 0), (0, 1))
    share = PF.visit_shares([a, b], (3, 2))
    assert share.shape == (2, 3)
    assert share.tolist() == [[1.0, 0.5, 0.0], [0.5, 0.0, 0.0]]
    assert PF.visit_shares([], (2, 2)).sum() == 0


def test_tsne_is_seeded():
    x = np.random.default_rng(0).normal(size=(12, 6))
    a, b = PF.tsne_embedding(x, seed=3), PF.tsne_embedding(x, seed=3)
    assert a.shape == (12, 2) and np.array_equal(a, b)
    assert PF.tsne_embedding(x[:1]).shape == (1, 2)


class _Rec:
    """The fields of an episode record the Figure 5 panels read."""

    def __init__(self, p, along, cost, ldp):
        self.p_true, self.p_true_along, self.cost_ratio, self.steps_after_ldp = p, along, cost, ldp


@pytest.mark.slow
def test_every_figure_labels_its_axes_and_says_what_its_bands_are(tmp_path, monkeypatch):
    saved = []
    real_save = F._save

    def keep(fig, path):  # inspect each figure before it is closed
        saved.append((path.name, [(ax.get_xlabel(), ax.get_ylabel(), ax.get_title(), ax.get_legend())
                                  for ax in fig.axes], [t.get_text() for t in fig.texts] +
                      [t.get_text() for lg in fig.legends for t in lg.get_texts()]))
        return real_save(fig, path)

    monkeypatch.setattr(F, "_save", keep)
    monkeypatch.setattr(PF, "_save", keep)  # the path figures save through the same helper
    rng = np.random.default_rng(1)
    results = {m: {s: [_Rec(rng.random(), rng.random(6), 1 + rng.random(), rng.integers(5)) for _ in range(8)]
                   for s in range(3)} for m in ("honest", "demp")}
    files = F.plot_figure5(results, tmp_path, title="t", smooth=2, unit="run", prefix="x_")
    assert [f.name for f in files] == [f"x_{n}" for n in F.FIGURE5_FILES]
    grid = GridMap.from_string(".....\n.@@..\n.....")
    problem = Problem(grid, (0, 0), [(4, 2), (4, 0)], true_goal=0)
    walks = [_walk((0, 0), (1, 0), (2, 0), (3, 0), (4, 1), (4, 2)), _walk((0, 0), (0, 1), (1, 2), (2, 2), (3, 2), (4, 2))]
    PF.plot_visit_heatmaps(grid, problem.goals, 0, problem.start, {"am": {"first": walks, "last": walks[:1]},
                                                                  "demp": {"first": walks[1:], "last": walks}},
                          tmp_path / "h.png", title="heat")
    PF.plot_tsne({"naive": walks * 3, "demp": walks[::-1] * 3}, (5, 3), tmp_path / "t.png", waypoints=4)
    # Wilson bounds a rounding error past p (p = 0 and p = 1) are drawn, not refused
    F.plot_pirate_capture({"am": {50: (0.5, 0.3, 0.7), 200: (1.0, 0.9, 1.0 - 1e-17)}, "demp": {50: (0.0, 3e-17, 0.3)}},
                          tmp_path / "p.png", trials=40)
    names = [s[0] for s in saved]
    assert names == [f"x_{n}" for n in F.FIGURE5_FILES] + ["h.png", "t.png", "p.png"]
    for name, axes, texts in saved:
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
        main = [a for a in axes if a[0] or a[1] or a[2]]
        assert main, name
    by = dict((s[0], s) for s in saved)
    # Figure 5: labelled axes; the bands and error bars say what they are
    for n in F.FIGURE5_FILES:
        (xl, yl, title, legend), *_ = by[f"x_{n}"][1]
        assert xl and yl
        said = (legend.get_title().get_text() if legend else "") + title
        # 3 runs are too few for a readable Student-t band (t = 4.3): every run is drawn, and it says so
        assert ("thin: each run" if "fig5a" in n or "fig5b" in n else "dots: each run") in said, n
        assert "Student" not in said
    # heatmaps: the colour bar and the legend say what the colours and the dashed line are
    heat_axes = by["h.png"][1]
    assert any("share of the window's paths" in a[0] for a in heat_axes)
    assert {"the window's last path (dashed)", "start", "true goal G*"} <= set(by["h.png"][2])
    assert [a[2] for a in heat_axes[:2]] == ["am\nfirst (2 paths)", "demp\nfirst (1 path)"]
    # t-SNE: two panels, labelled, a colour bar for the episode
    tsne_axes = by["t.png"][1]
    assert [a[2] for a in tsne_axes[:2]] == ["naive: 6 paths", "demp: 6 paths"]
    assert tsne_axes[0][0] == "t-SNE 1" and tsne_axes[0][1] == "t-SNE 2" and tsne_axes[-1][1] == "episode"
    # pirates: Wilson intervals named
    (xl, yl, _, legend), = by["p.png"][1]
    assert "interactions" in xl and yl == "capture probability"
    assert " ".join(legend.get_title().get_text().split()) == "error bars: 95 % Wilson interval over 40 trials"


def test_bands_from_five_runs_every_run_drawn_below(tmp_path):
    """Few runs: the t factor (12.7 at N = 2) makes a band that covers most of the axis, so each run is
    drawn as a thin line; from :data:`BAND_MIN_RUNS` runs on, the mean with its 95 % t band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    x = np.arange(10)
    rng = np.random.default_rng(0)
    for n, bands, lines in ((1, 0, 1), (2, 0, 3), (F.BAND_MIN_RUNS - 1, 0, F.BAND_MIN_RUNS), (F.BAND_MIN_RUNS, 1, 3)):
        fig, ax = plt.subplots()
        F.plot_band(ax, x, rng.random((n, 10)), "m", "C0")
        assert sum(isinstance(c, PolyCollection) for c in ax.collections) == bands, n
        assert len(ax.lines) == lines, n  # the mean, plus each run or the band's two edges
        plt.close(fig)
    assert "Student-t" in F.spread_words(5) and "t factor 12.7" in F.spread_words(2)
    assert F.spread_words(1) == "bands: none (one run)" and "dot on its bar" in F.spread_words(3, kind="error bars")
    assert F.ci_title(5, "seed") == "mean ± 95 % CI over 5 seeds (Student t)"
