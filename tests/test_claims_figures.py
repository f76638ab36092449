"""The figures behind ``results/learning/CLAIMS.md`` (issue 29, item 5): one colour per method in every
figure, the pirate capture with its intervals over the seeds (hand-computed and against the committed
studies), and the M ablation's figure with its 95 % intervals redrawn from a committed ``runs.csv``."""

from __future__ import annotations

import json
import math
import tarfile
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from dpp.errors import DPPError
from dpp.game import figures as F
from dpp.game.palette import CYCLE, METHOD_COLOURS, method_colours
from dpp.game.pirate_calibration import (capture_for_figure, merge_pirate_studies, paired_seed_difference,
                                         seed_capture)

ROOT = Path(__file__).resolve().parents[1]
EVAL = "demp:profile=adaptive:meta_query=next"


# -- one palette ------------------------------------------------------------------------------------
def test_a_method_has_one_colour_whatever_the_figures_order():
    a = method_colours(["frozen", "naive:profile=adaptive", EVAL, f"{EVAL}:beta=0"])
    b = method_colours([f"{EVAL}:beta=0", EVAL, "naive:profile=adaptive", "frozen"])  # the diagnostics' order
    assert a == b
    # Figure 5 of the learning evaluation (committed, its records not): frozen blue, naive orange, DeMP green, β = 0 red
    assert [a[m] for m in ("frozen", "naive:profile=adaptive", EVAL, f"{EVAL}:beta=0")] == list(CYCLE[:4])
    # a display label colours as its method; an unknown method takes a colour no named method of the figure uses
    c = method_colours(["DeMP (adaptive)", "mine", "frozen", "yours"])
    assert c["DeMP (adaptive)"] == METHOD_COLOURS[EVAL]
    assert c["mine"] == CYCLE[1] and c["yours"] == CYCLE[3]  # CYCLE[0] and CYCLE[2] are taken
    assert method_colours(["frozen"], {"frozen": "k"}) == {"frozen": "k"}
    assert len(set(METHOD_COLOURS.values())) == len(METHOD_COLOURS)  # no two named methods alike


class _Rec:
    def __init__(self, p, info):
        self.p_true, self.info = p, info


def test_the_diagnostics_and_figure5_colour_a_method_alike(tmp_path, monkeypatch):
    """The learning-diagnostics figure drew its methods in the cycle of its own (alphabetical) order; now
    each method's lines have the colour Figure 5 gives it."""
    from matplotlib.colors import to_hex

    seen: dict[str, dict[str, str]] = {}
    real = F._save

    def keep(fig, path):
        colours = {}
        for ax in fig.axes:
            for line in ax.get_lines():
                if not line.get_label().startswith("_"):
                    colours[line.get_label()] = to_hex(line.get_color())
        seen[path.name] = colours
        return real(fig, path)

    monkeypatch.setattr(F, "_save", keep)
    info = {"tv_init": 0.1, "kl_init": 0.2, "tv_prev": 0.1, "critic_ev": 0.5, "temperature": 0.02}
    runs = {m: [[_Rec(0.5, info) for _ in range(4)] for _ in range(2)]
            for m in (EVAL, f"{EVAL}:beta=0", "frozen", "naive:profile=adaptive")}
    F.plot_learning_diagnostics(runs, tmp_path / "d.png", smooth=1)
    F.plot_p_true_over_episodes({m: {0: _Series(), 1: _Series()} for m in reversed(list(runs))}, tmp_path / "a.png",
                                smooth=1)
    assert seen["d.png"] == seen["a.png"]
    assert seen["d.png"]["frozen"] == CYCLE[0] and seen["d.png"][EVAL] == CYCLE[2]


class _Series(F.RunSeries):
    def __init__(self):
        super().__init__(np.full(4, 0.5), np.full(3, 0.5), np.ones(4), np.zeros(4))


# -- pirates over seeds -----------------------------------------------------------------------------
def _study(method, seed, captured, trials=10, interactions=(50, 200)):
    return {"identity": {"problem": "p", "method": method, "seed": seed, "interactions": list(interactions),
                         "trials": trials},
            "pirate_rule": "anywhere",
            "results": {str(n): {"trials": trials, "captured": c, "reference_captured": {"omniscient": trials, "blind": 2}}
                        for n, c in zip(interactions, captured)}}


def _pirates(by_method, trials=10, interactions=(50, 200)):
    return {"problem": "p", "rule": "anywhere", "trials": trials, "pirates": 1, "interactions": list(interactions),
            "methods": list(by_method), "config": {"observer": "lstm"},
            "results": {m: {str(s): _study(m, s, caps, trials, interactions) for s, caps in enumerate(seeds)}
                        for m, seeds in by_method.items()}}


def test_seed_capture_is_the_t_interval_over_the_seeds_by_hand():
    p = _pirates({"a": [(10, 9), (8, 9), (6, 9)], "b": [(10, 10), (10, 8), (10, 10)]})
    got = seed_capture(p)
    x = np.array([1.0, 0.8, 0.6])
    half = stats.t.ppf(0.975, 2) * x.std(ddof=1) / math.sqrt(3)  # 4.303 × 0.2 / √3
    assert got["a"][50] == pytest.approx((0.8, 0.8 - half, 0.8 + half))
    assert got["a"][200] == pytest.approx((0.9, 0.9, 0.9))  # equal seeds: no spread
    # paired by seed: a − b at 50 is (0, −0.2, −0.4): mean −0.2, t interval over the three differences
    d = paired_seed_difference(p, "a", "b")
    dx = np.array([0.0, -0.2, -0.4])
    h = stats.t.ppf(0.975, 2) * dx.std(ddof=1) / math.sqrt(3)
    assert d[50] == pytest.approx((-0.2, -0.2 - h, -0.2 + h, 3))
    assert d[200][:3] == pytest.approx((0.9 - 28 / 30, 0.9 - 28 / 30 - stats.t.ppf(0.975, 2) * np.std([-0.1, 0.1, -0.1], ddof=1) / math.sqrt(3),
                                        0.9 - 28 / 30 + stats.t.ppf(0.975, 2) * np.std([-0.1, 0.1, -0.1], ddof=1) / math.sqrt(3)))
    with pytest.raises(DPPError, match="no studies of 'c'"):
        paired_seed_difference(p, "c", "a")


def test_the_figure_takes_seed_intervals_from_two_seeds_and_wilson_from_one():
    many = _pirates({"a": [(10, 9), (8, 9)]})
    cap, refs, words = capture_for_figure(many)
    assert "Student-t" in words and "2 seeds" in words and cap["a"][50][0] == pytest.approx(0.9)
    assert refs["a"][50] == {"omniscient": 1.0, "blind": 0.2}
    one = _pirates({"a": [(8, 9)]})
    cap, _, words = capture_for_figure(one)
    from dpp.stats import wilson_interval

    assert "Wilson" in words and cap["a"][50] == pytest.approx((0.8, *wilson_interval(8, 10)))


def test_the_legend_says_which_interval(tmp_path, monkeypatch):
    titles = []
    real = F._save
    monkeypatch.setattr(F, "_save", lambda fig, path: (titles.append(fig.axes[0].get_legend().get_title().get_text()),
                                                      real(fig, path))[1])
    F.plot_pirate_capture({"am": {50: (0.5, 0.3, 0.7)}}, tmp_path / "p.png", trials=40)
    F.plot_pirate_capture({"am": {50: (0.5, 0.3, 0.7)}}, tmp_path / "q.png", trials=40, interval="over 5 seeds")
    assert " ".join(titles[0].split()) == "error bars: 95 % Wilson interval over 40 trials"
    assert titles[1] == "over 5 seeds"


def test_merging_a_study_of_other_settings_is_refused():
    p = _pirates({"a": [(10, 9)]})
    merged = merge_pirate_studies(p, [_study("b", 0, (5, 5))])
    assert merged["methods"] == ["a", "b"] and merged["results"]["b"]["0"]["results"]["50"]["captured"] == 5
    assert "b" not in p["results"]  # the input is left as it was
    with pytest.raises(DPPError, match="20 trials"):
        merge_pirate_studies(p, [_study("b", 0, (5, 5), trials=20)])


def _tar(path: Path, docs: dict) -> None:
    import io

    with tarfile.open(path, "w:xz") as tar:
        for name, doc in docs.items():
            data = json.dumps(doc).encode()
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))


def test_redraw_reads_archives_and_runs_nothing(tmp_path):
    from dpp.studies import pirate_study

    base = _pirates({"frozen": [(10, 10), (10, 9)], "naive": [(9, 9), (8, 7)]})
    _tar(tmp_path / "a.tar.xz", {"pirates/pirates.json": base})
    _tar(tmp_path / "b.tar.xz", {f"{EVAL}-seed{s}.json": _study(EVAL, s, c) for s, c in enumerate([(9, 8), (7, 6)])})
    assert pirate_study.main(["--from-studies", str(tmp_path / "a.tar.xz"), str(tmp_path / "b.tar.xz"),
                              "--out", str(tmp_path / "out")]) == 0
    info = json.loads((tmp_path / "out" / "capture-by-seed.json").read_text())
    assert set(info["capture"]) == {"frozen", "naive", EVAL}
    # EVAL − frozen at 50: seeds 0.9 − 1.0 and 0.7 − 1.0, mean −0.2
    assert info["paired"]["frozen"]["50"][0] == pytest.approx(-0.2) and info["paired"]["frozen"]["50"][3] == 2
    assert (tmp_path / "out" / "pirate_capture.png").read_bytes()[:4] == b"\x89PNG"
    assert "| DeMP (adaptive) | 2 |" in (tmp_path / "out" / "capture-by-seed.md").read_text()
    # no pirates.json among the sources: said, nothing written
    assert pirate_study.main(["--from-studies", str(tmp_path / "b.tar.xz"), "--out", str(tmp_path / "o2")]) == 2


def test_the_committed_pirate_table_is_the_committed_studies_over_seeds():
    """``results/pirates/demp-next/capture-by-seed.json`` recomputed from the two committed archives."""
    from dpp.studies.pirate_study import read_studies

    p = read_studies([ROOT / "results/paper/pirates.tar.xz", ROOT / "results/pirates/demp-next/studies.tar.xz"])
    assert len(p["results"]) == 9 and all(len(by) == 5 for by in p["results"].values())
    d = paired_seed_difference(p, EVAL, "frozen")
    assert [round(v, 3) for v in d[400][:3]] == [-0.074, -0.259, 0.111]  # CLAIMS.md's pirates row
    assert [round(v, 3) for v in paired_seed_difference(p, EVAL, "honest")[200][:3]] == [0.068, 0.036, 0.100]
    committed = json.loads((ROOT / "results/pirates/demp-next/capture-by-seed.json").read_text())
    assert committed["paired"]["frozen"]["400"][:3] == pytest.approx(list(d[400][:3]))
    assert committed["capture"][EVAL]["400"] == pytest.approx(list(seed_capture(p)[EVAL][400]))


# -- the M ablation's figure from runs.csv ----------------------------------------------------------
def test_the_m_ablation_figure_draws_t_intervals_from_the_committed_runs_csv(tmp_path, monkeypatch):
    import matplotlib.figure

    from dpp.studies import learning_claims, m_ablation

    drawn = {}
    real = matplotlib.figure.Figure.savefig

    def keep(fig, path, *a, **k):
        for ax in fig.axes:
            for c in ax.containers:  # one ErrorbarContainer per method
                label = c.get_label()
                bars = c.lines[2]
                segs = bars[0].get_segments()
                drawn[label] = [(s[0][1], s[1][1]) for s in segs]
        return real(fig, path, *a, **k)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    csv = ROOT / "results/learning/ablation-M/runs.csv"
    assert m_ablation.main(["--runs", str(csv), "--figure-only", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "ablation_M.png").is_file() and not (tmp_path / "ablation.md").exists()
    runs = learning_claims.runs_from_csv(csv)
    late = np.array([r["p_true"]["351-400"] for (m, _, _), r in sorted(runs.items()) if m == "frozen"])
    half = stats.t.ppf(0.975, late.size - 1) * late.std(ddof=1) / math.sqrt(late.size)
    lo, hi = drawn["frozen (40 runs)"][2]  # the third window, 351-400
    assert (lo, hi) == pytest.approx((late.mean() - half, late.mean() + half))
    assert set(drawn) == {f"M={m} (40 runs)" for m in (1, 2, 4, 8)} | {"naive (40 runs)", "frozen (40 runs)"}
    # the CPU seconds come back from runs.csv: claim 4 of the ablation as committed (+38.0 s, M8 − M2)
    res = m_ablation.ablation(runs, m_ablation.BASE, [1, 2, 4, 8], "naive:profile=adaptive", "frozen")
    assert round(res["claims"]["costlier"]["result"]["mean"], 1) == 38.0
    assert res["claims"]["costlier"]["verdict"] == "held"


# -- the claims' matched-cost column ----------------------------------------------------------------
def test_cost_match_rule_and_the_committed_claims_regenerate_from_runs_csv(tmp_path):
    """``cost_match`` on hand cases at the margin, and ``eval/claims.md`` made again from its committed
    ``runs.csv`` gives the committed file (the numbers of ``CLAIMS.md``, with the matched-cost column)."""
    from dpp.studies import learning_claims as C

    assert C.cost_match({"mean": 0.0, "ci_lo": -0.05, "ci_hi": 0.05}) == "matched"  # the margin is inside
    assert C.cost_match({"mean": 0.1, "ci_lo": 0.0501, "ci_hi": 0.2}) == "unmatched"
    assert C.cost_match({"mean": -0.1, "ci_lo": -0.2, "ci_hi": -0.0501}) == "unmatched"
    assert C.cost_match({"mean": 0.05, "ci_lo": 0.04, "ci_hi": 0.06}) == "undecided"
    for d in ("eval", "eval-drl-100"):
        assert C.main(["--runs", str(ROOT / f"results/learning/{d}/runs.csv"), "--demp",
                       "demp:profile=adaptive:meta_query=next,naive:profile=adaptive,demp", "--out", str(tmp_path / d)]) == 0
        made = (tmp_path / d / "claims.md").read_text().replace(str(ROOT) + "/", "")
        assert made == (ROOT / f"results/learning/{d}/claims.md").read_text()
    text = (tmp_path / "eval-drl-100" / "claims.md").read_text()
    # DeMP (adaptive) − naive (adaptive) on drl-100: less recognised late, at a far lower cost
    assert "| naive (adaptive) | 40 | +0.125 [+0.083, +0.168] |" in text and "| -0.457 [-0.490, -0.424] | unmatched |" in text
