"""The deception–cost frontier against the learning observer: the learners at several budgets (issue 29 item 3).

The static frontier (:mod:`dpp.game.frontier`, ``python -m dpp frontier``) places fixed routes against
a fixed observer.  Against the learning observer the question is the same one asked of agents that learn:
at a matched cost, who is least often read as heading for the true goal?  This study runs, on one suite
(default ``drl-49``) and the default learned observer, the grid

* the learners ``naive:profile=adaptive``, ``demp:profile=adaptive:meta_query=next`` and ``anticipate``
  and their ``frozen`` control, each at every budget of ``--budgets`` (default 1.1, 1.25, 1.5, 2.0; the
  budget caps the walk at ``budget · C*``: :class:`learners.config.LearnerConfig` ``budget``,
  :class:`learners.anticipate.AnticipateConfig` ``budget``), spelled ``NAME:budget=B``, naive and DeMP with the
  settings ``results/learning/TUNING-BUDGET.md`` chose for ``B`` (:data:`TUNED`: r(G*) = 1 at 1.1,
  α = 1e-3 at 1.25, r(G*) = 10 at 1.5);
* the static methods ``honest``, ``am``, ``deam``, ``ds1`` once each (at their own cost);

and reports P(G*|ζ) over episodes 351–400 against the mean cost ratio over the same episodes::

    python -m dpp study learning_frontier --run --suite drl-49 --seeds 3 --episodes 400 --out OUT
    python -m dpp study learning_frontier --tables-only --out OUT \\
        --runs results/learning/eval/runs.csv        # reuse budget-2 runs that pair (see below)

**The runs** (``--run``, resumable: a rerun finds the finished runs) go to one experiment folder per stage,
``OUT/runs/static`` and ``OUT/runs/budget-B``, in the order static, then budgets 1.25, 1.5, 1.1, 2.0
(:data:`PRIORITY`; the runner works problem by problem, so a grid cut short by compute keeps whole
budgets).  Every folder reads its pretrained observers from one cache, ``OUT/observers``
(``run_experiment(cache_dir=OUT)``), so that every method of a (problem, seed) faces the very same
observer weights, as in one folder (``observer_weights_sha256`` of ``index.json``, checked when pairing).
``--observers-from DIR`` copies the pretrained observers of another experiment (checked against the
weights its runs recorded) into that cache first, so that new runs pair with that experiment's runs by
their weights.

**Reuse.** ``--experiment DIR`` / ``--runs CSV`` add runs of earlier grids (e.g. the budget-2 runs of
``results/learning/eval``): a method spelled without a budget is read at its default budget
(``frozen``, ``naive:profile=adaptive``, ``demp:profile=adaptive:meta_query=next`` at
``LearnerConfig.budget`` = 2; ``anticipate`` without a budget has AM's cost as its budget and is not
on the grid).  A run of ``OUT/runs`` wins over one of another source; with ``--run``, a method whose
every (problem, seed) is in another source is not run again, nor a problem whose every run of a stage's
other methods is (so a stage cut short, whose records were lost, goes on from the ``runs.csv`` its report
wrote: ``--run --runs OLD/runs.csv``).  Runs pair only when they faced one
observer (:func:`dpp.studies.learning_claims.pair_by_observer`: equal weights, or equal configuration
key where a run predates the weight hashes, said how many; ``--run`` skips only methods whose reused runs
name their weights, since a configuration key on another machine or torch is another observer): a
(problem, seed) whose runs faced
different weights is refused, or with ``--allow-mixed-observers`` left out of every interval and listed.

**The report** (``OUT/frontier.md``, ``OUT/frontier.json``, ``OUT/frontier.png``, and ``OUT/runs.csv``: every
run used, under the study's method names):

* one point per (method, budget): mean P(G*|ζ) over the window (y) and mean cost ratio over the window
  (x; from the run records, or over all episodes where a reused run's records are absent, counted), each
  with its 95 % Student-t interval **over runs** (the (problem, seed) runs; the figure's intervals, or
  over problems' means with ``--intervals problem``); a line joins each learner's budgets;
* the verdicts at matched cost, per budget ``b``: DeMP − naive, anticipate − DeMP, anticipate − naive,
  and each learner − frozen, all at budget ``b``, of P(G*) over the window, paired by run and by problem
  (each problem's mean over its seeds, then the t interval over problems: runs within a problem
  correlate, 0.14–0.34 on ``drl-49``, so the by-problem interval is the conservative one), with the
  paired cost-ratio differences (over the window, and over all episodes) beside them.

**The rule**, fixed before any run: ``A`` is *below* ``B`` at budget ``b`` when the by-run 95 % interval
of ``A − B`` (P(G*|ζ) over episodes 351–400) lies below 0, *above* when it lies above 0, and *not shown*
otherwise; a finding by run whose by-problem interval contains 0 is said to be so ("by run, not by
problem").  Beside it the cost: when the by-run interval of the cost-ratio difference over the window
excludes 0, the lower (or higher) P(G*) comes with a longer (or shorter) walk and the reading says so;
the budget caps both walks alike, so "matched cost" is the budget, and the measured cost difference says
how well it is matched.  So "is DeMP below naive at the same budget?" is the verdict of DeMP − naive per
budget, and "where is the anticipating agent?" its two verdicts and its points.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from dpp.errors import DPPError
from dpp.game.palette import method_colour
from dpp.stats import paired_t_interval

from .compare import _by_problem, _side, window_cost_ratio, window_mean
from .learning_claims import (add_pairing_arg, pair_by_observer, paired, pairing_text, runs_from_csv,
                              runs_from_experiment, write_runs_csv)

__all__ = ["BUDGETS", "PRIORITY", "LEARNERS", "TUNED", "TUNED_LEARNERS", "STATIC", "PAIRS", "WINDOW", "method_name", "canonical",
           "stages", "collect", "window_p_true", "frontier", "markdown", "plot_learning_frontier", "run_grid",
           "main"]

#: The budgets of issue 29 item 3, in multiples of the optimal cost C*.
BUDGETS: tuple[float, ...] = (1.1, 1.25, 1.5, 2.0)
#: The order the budgets are run in (a grid cut short keeps the first ones whole).
PRIORITY: tuple[float, ...] = (1.25, 1.5, 1.1, 2.0)
#: The learners by short name, as the runner spells them without their budget.
LEARNERS: dict[str, str] = {"frozen": "frozen", "naive": "naive:profile=adaptive",
                            "demp": "demp:profile=adaptive:meta_query=next", "anticipate": "anticipate"}
#: The learners' settings chosen for a budget by ``results/learning/TUNING-BUDGET.md``'s rule (written before
#: its runs, on tuning seeds 100-101 only), added to ``naive`` and ``demp`` (DeMP's episode level) at that
#: budget; a budget not here keeps ``adaptive`` (b = 2 is ``TUNING.md``'s own).  ``frozen`` and
#: ``anticipate`` have none (the frozen control never updates; the anticipating agent was not tuned).
TUNED: dict[float, dict[str, str]] = {1.1: {"arrival_reward": "1"}, 1.25: {"alpha": "0.001"},
                                       1.5: {"arrival_reward": "10"}}
#: The learners that take :data:`TUNED`'s settings.
TUNED_LEARNERS: tuple[str, ...] = ("naive", "demp")
#: The static methods, run once each at their own cost.
STATIC: tuple[str, ...] = ("honest", "am", "deam", "ds1")
#: The paired questions at each budget: (A, B) of ``A − B``, by short learner name.
PAIRS: tuple[tuple[str, str], ...] = (("demp", "naive"), ("anticipate", "demp"), ("anticipate", "naive"),
                                      ("naive", "frozen"), ("demp", "frozen"), ("anticipate", "frozen"))
#: The window of the question (1-based episodes).
WINDOW = "351-400"
#: Display names of the learners.
NAMES = {"frozen": "frozen", "naive": "naive (adaptive)", "demp": "DeMP (adaptive)", "anticipate": "anticipate"}


def _budget_text(b: float) -> str:
    return f"{float(b):g}"


def method_name(learner: str, budget: float) -> str:
    """The runner's name of ``learner`` (a key of :data:`LEARNERS`) at ``budget``: ``naive:profile=adaptive:budget=1.1``,
    with the settings :data:`TUNED` chose for that budget (``naive:profile=adaptive:budget=1.25:alpha=0.001``).

    Raises
    ------
    DPPError
        An unknown learner or a budget below 1.
    """
    if learner not in LEARNERS:
        raise DPPError(f"unknown learner {learner!r}; choose one of {', '.join(LEARNERS)}")
    if not (math.isfinite(float(budget)) and float(budget) >= 1.0):
        raise DPPError(f"a budget is a cost ratio >= 1 (1 = the optimal walk only), got {budget!r}")
    extra = "".join(f":{k}={v}" for k, v in _tuned(learner, budget).items())
    return f"{LEARNERS[learner]}:budget={_budget_text(budget)}{extra}"


def _tuned(learner: str, budget: float) -> dict[str, str]:
    """The settings :data:`TUNED` adds to ``learner`` at ``budget`` (none for a learner or budget it does not name)."""
    if learner not in TUNED_LEARNERS:
        return {}
    for b, settings in TUNED.items():
        if math.isclose(float(b), float(budget)):
            return dict(settings)
    return {}


def _default_budget(learner: str) -> float | None:
    """The budget a learner's name without one has: LearnerConfig's default; None for ``anticipate``
    (AM's cost ratio, which is not a point of the grid)."""
    if learner == "anticipate":
        return None
    from learners.config import LearnerConfig

    return float(LearnerConfig().budget)


def canonical(method: str) -> tuple[str, float | None] | None:
    """``(short name, budget)`` of a run's method when it is one of the study's: ``("naive", 1.25)`` for
    ``naive:profile=adaptive:budget=1.25`` (settings in any order), ``("naive", 2.0)`` for
    ``naive:profile=adaptive`` (the default budget), ``("am", None)`` for a static method, a learner at a
    budget of :data:`TUNED` only with its settings; None for any other method (a learner with other settings, ``naive`` of the paper's profile, ``anticipate`` without a
    budget, a static method with settings).

    Examples
    --------
    >>> canonical("demp:meta_query=next:budget=2:profile=adaptive")
    ('demp', 2.0)
    >>> canonical("demp:profile=adaptive:meta_query=next:budget=1.5")  # not TUNED's setting at 1.5
    >>> canonical("demp:profile=adaptive:meta_query=next:budget=1.5:arrival_reward=10")
    ('demp', 1.5)
    >>> canonical("frozen"), canonical("am"), canonical("demp:profile=adaptive:meta_query=next:beta=0")
    (('frozen', 2.0), ('am', None), None)
    """
    from dpp.game.names import split_settings

    try:
        kind, settings = split_settings(method)
    except DPPError:
        return None
    kinds = {split_settings(base)[0] for base in LEARNERS.values()}
    if kind not in kinds:  # a static method: by its name alone (one with settings is another method)
        return (kind, None) if not settings else None
    for short, base in LEARNERS.items():
        b_kind, b_settings = split_settings(base)
        if kind != b_kind:
            continue
        if "budget" not in settings:
            budget = _default_budget(short)
        else:
            try:
                budget = float(settings["budget"])
            except ValueError:
                return None
        if budget is None:
            continue
        # the study's method at that budget carries exactly the base's settings and TUNED's for it
        rest = {k: v for k, v in settings.items() if k != "budget"}
        want = dict(b_settings, **_tuned(short, budget))
        if _same_settings(rest, want):
            return short, budget
    return None


def _same_settings(a: dict[str, str], b: dict[str, str]) -> bool:
    """Equal setting dicts, numbers compared as numbers (``alpha=1e-3`` is ``alpha=0.001``)."""
    if a.keys() != b.keys():
        return False
    for k in a:
        if a[k] == b[k]:
            continue
        try:
            if not math.isclose(float(a[k]), float(b[k])):
                return False
        except ValueError:
            return False
    return True


def stages(budgets=BUDGETS, static=STATIC, learners=tuple(LEARNERS)) -> list[tuple[str, list[str]]]:
    """The run stages: ``[(folder name, methods)]``, the static methods first, then each budget in the
    order of :data:`PRIORITY` (budgets not in it after, in the order given), each with ``learners``
    (keys of :data:`LEARNERS`) at that budget.

    Examples
    --------
    >>> [name for name, _ in stages((1.1, 1.25, 2.0))]
    ['static', 'budget-1.25', 'budget-1.1', 'budget-2']
    >>> stages((1.5,), static=(), learners=("frozen", "anticipate"))
    [('budget-1.5', ['frozen:budget=1.5', 'anticipate:budget=1.5'])]
    """
    bad = [k for k in learners if k not in LEARNERS]
    if bad:
        raise DPPError(f"unknown learner(s) {', '.join(bad)}; choose of {', '.join(LEARNERS)}")
    budgets = [float(b) for b in budgets]
    order = [b for b in PRIORITY if b in budgets] + [b for b in budgets if b not in PRIORITY]
    out = [("static", list(static))] if static else []
    out += [(f"budget-{_budget_text(b)}", [method_name(k, b) for k in LEARNERS if k in learners]) for b in order]
    return out


def _key(short: str, budget: float | None) -> str:
    return short if budget is None else method_name(short, budget)


def collect(own: list[dict], extra: list[dict]) -> tuple[dict, list[dict]]:
    """The study's runs under their canonical names (:func:`method_name`; static methods as they are).

    Parameters
    ----------
    own : list of dict
        ``{(method, problem, seed): run}`` of the study's folders (they win).
    extra : list of dict
        Of other sources (reused where ``own`` lacks the run).

    Returns
    -------
    (dict, list of dict)
        ``{(name, problem, seed): run}`` and the reused runs ``[{"method", "as", "problem", "seed", "source"}]``.
    """
    runs: dict = {}
    reused: list[dict] = []
    for i, group in enumerate(list(own) + list(extra)):
        for (m, p, s), r in sorted(group.items()):
            c = canonical(m)
            if c is None:
                continue
            k = (_key(*c), p, s)
            if k in runs:
                continue
            runs[k] = {**r, "method_as_run": m}
            if i >= len(own):
                reused.append({"method": m, "as": k[0], "problem": p, "seed": s, "source": r.get("source")})
    return runs, reused


def window_p_true(run: dict, window: str) -> float | None:
    """A run's mean P(G*|ζ) over ``window`` ("FIRST-LAST", 1-based): its summary's value where the runner
    computed that window, else from its record file (None when neither covers the window)."""
    v = (run.get("p_true") or {}).get(window)
    if v is not None:
        return float(v)
    return window_mean(run, "p_true", window)


def _interval(xs) -> dict:
    """Mean of ``xs`` with its 95 % Student-t interval (:func:`dpp.stats.paired_t_interval` against 0)."""
    xs = [float(x) for x in xs]
    return paired_t_interval(xs, [0.0] * len(xs))


def _point(runs: dict, name: str, window: str) -> dict | None:
    """The frontier point of method ``name``: P(G*) and cost ratio over ``window``, over runs and over problems."""
    ps, cs, per_p, per_c, from_all = [], [], {}, {}, 0
    for (m, p, s), r in sorted(runs.items()):
        if m != name:
            continue
        pv = window_p_true(r, window)
        cv = window_cost_ratio(r, window)
        if cv is not None:  # kept in runs.csv (write_runs_csv), so the page redraws once the records are gone
            r.setdefault("cost_ratio_window", {})[window] = cv
        if cv is None and r.get("cost_ratio") is not None:  # a reused run without its records
            cv, from_all = float(r["cost_ratio"]), from_all + 1
        if pv is None or cv is None:
            continue
        ps.append(pv)
        cs.append(cv)
        per_p.setdefault(p, []).append(pv)
        per_c.setdefault(p, []).append(cv)
    if not ps:
        return None
    return {"runs": len(ps), "problems": sorted(per_p), "cost_from_all_episodes": from_all,
            "p_true": _interval(ps), "cost_ratio": _interval(cs),
            "p_true_by_problem": _interval([np.mean(v) for _, v in sorted(per_p.items())]),
            "cost_ratio_by_problem": _interval([np.mean(v) for _, v in sorted(per_c.items())])}


def _cost_phrase(r: dict) -> str:
    side = _side(r)
    return {"above": "at a higher cost", "below": "at a lower cost"}.get(side, "at a cost not shown to differ")


def _difference(runs: dict, a: str, b: str, window: str) -> dict:
    """``A − B`` over ``window``: P(G*) and cost ratio, by run and by problem, and the verdict (module docstring)."""
    p_val = lambda r: window_p_true(r, window)  # noqa: E731
    c_val = lambda r: window_cost_ratio(r, window)  # noqa: E731
    all_cost = lambda r: r.get("cost_ratio")  # noqa: E731
    by_run = paired(runs, a, b, p_val)
    out = {"a": a, "b": b, "p_true": {"by_run": by_run, "by_problem": _by_problem(runs, a, b, p_val)},
           "cost_ratio": {"by_run": paired(runs, a, b, c_val), "by_problem": _by_problem(runs, a, b, c_val)},
           "cost_ratio_all": {"by_run": paired(runs, a, b, all_cost), "by_problem": _by_problem(runs, a, b, all_cost)}}
    side = "no data" if by_run["n"] == 0 else _side(by_run)
    out["verdict"] = side
    out["by_problem_too"] = side in ("below", "above") and _side(out["p_true"]["by_problem"]) == side
    return out


def _reading(d: dict, budget: float) -> str:
    na, nb = NAMES[canonical(d["a"])[0]], NAMES[canonical(d["b"])[0]]
    v = d["verdict"]
    if v == "no data":
        return f"{na} − {nb} at budget {_budget_text(budget)}: no paired runs"
    if v == "not shown":
        return f"{na} − {nb} at budget {_budget_text(budget)}: not shown (the by-run interval contains 0)"
    windowed = bool(d["cost_ratio"]["by_run"]["n"])  # else the runs' records are absent: cost over all episodes
    cost = d["cost_ratio"]["by_run"] if windowed else d["cost_ratio_all"]["by_run"]
    return (f"{na} {v} {nb} at budget {_budget_text(budget)} "
            f"({'by run and by problem' if d['by_problem_too'] else 'by run, not by problem'}), {_cost_phrase(cost)}"
            + ("" if windowed else " (cost over all episodes)"))


def frontier(runs: dict, budgets=BUDGETS, static=STATIC, window: str = WINDOW, allow_mixed: bool = False,
             learners=tuple(LEARNERS)) -> dict:
    """The points and the verdicts of the study (module docstring) from its runs (:func:`collect`).

    Parameters
    ----------
    runs : dict
        ``{(name, problem, seed): run}`` under the canonical names.
    budgets : sequence of float
    static : sequence of str
    window : str
        ``"FIRST-LAST"`` (1-based episodes), default 351–400.
    allow_mixed : bool
        Leave out (problem, seed) whose runs faced different observer weights instead of refusing.
    learners : sequence of str
        The keys of :data:`LEARNERS` to report (the pairs of :data:`PAIRS` among them).

    Returns
    -------
    dict
        ``points`` (``[{"method", "learner", "budget", ...}]``, :func:`_point`'s fields; a method without
        runs has ``runs = 0``), ``verdicts`` (``{budget text: [difference]}``), ``pairing``.

    Raises
    ------
    SystemExit
        Runs of one (problem, seed) that faced different observer weights, without ``allow_mixed``.
    """
    runs, pairing = pair_by_observer(runs, allow_mixed=allow_mixed)
    points = []
    for m in static:
        points.append({"method": m, "learner": m, "budget": None, **(_point(runs, m, window) or {"runs": 0})})
    for k in [k for k in LEARNERS if k in learners]:
        for b in sorted(float(x) for x in budgets):
            name = method_name(k, b)
            points.append({"method": name, "learner": k, "budget": b, **(_point(runs, name, window) or {"runs": 0})})
    verdicts: dict = {}
    for b in sorted(float(x) for x in budgets):
        rows = []
        for a, c in [(a, c) for a, c in PAIRS if a in learners and c in learners]:
            d = _difference(runs, method_name(a, b), method_name(c, b), window)
            d["reading"] = _reading(d, b)
            rows.append(d)
        verdicts[_budget_text(b)] = rows
    return {"window": window, "budgets": [float(b) for b in budgets], "static": list(static), "points": points,
            "verdicts": verdicts, "pairing": pairing}


def _iv(r: dict | None, digits: int = 3, signed: bool = False) -> str:
    if not r or r.get("mean") is None:
        return "–"
    f = f"{{:{'+' if signed else ''}.{digits}f}}"
    return f"{f.format(r['mean'])} [{f.format(r['ci_lo'])}, {f.format(r['ci_hi'])}]"


def markdown(res: dict) -> str:
    """The study's page: the points, the verdicts per budget, the pairing and the reused runs."""
    w = res["window"]
    lines = [f"# The frontier against the learning observer: {res.get('suite', '')}", "",
             "Made by `python -m dpp study learning_frontier`"
             + (" from " + ", ".join(f"`{s}`" for s in res["sources"]) if res.get("sources") else "") + ".",
             f"P(G*|ζ) and cost ratio (walked / optimal cost) are means over episodes {w}; intervals are 95 % "
             "Student-t, **by run** over the (problem, seed) runs, and **by problem** over each problem's mean "
             "over its seeds (runs within a problem correlate: the by-problem interval is the conservative one).",
             "", f"## The points (P(G*|ζ) and cost ratio over episodes {w})", "",
             "| method | budget | runs | problems | P(G*) by run | P(G*) by problem | cost ratio by run | "
             "cost ratio by problem |", "|---|---|---|---|---|---|---|---|"]
    for pt in res["points"]:
        b = "own cost" if pt["budget"] is None else _budget_text(pt["budget"])
        name = NAMES.get(pt["learner"], pt["learner"])
        if not pt["runs"]:
            lines.append(f"| {name} | {b} | 0 | – | – | – | – | – |")
            continue
        note = f" ({pt['cost_from_all_episodes']} over all episodes)" if pt["cost_from_all_episodes"] else ""
        lines.append(f"| {name} | {b} | {pt['runs']} | {len(pt['problems'])} | {_iv(pt['p_true'])} | "
                     f"{_iv(pt['p_true_by_problem'])} | {_iv(pt['cost_ratio'])}{note} | {_iv(pt['cost_ratio_by_problem'])} |")
    tuned = [f"at {_budget_text(b)}: " + ", ".join(f"{k} = {v}" for k, v in st.items()) for b, st in TUNED.items()]
    lines += ["", "The learners' settings: `adaptive` at every budget, with the change "
              "`results/learning/TUNING-BUDGET.md` chose for naive and DeMP's episode level on tuning seeds ("
              + "; ".join(tuned) + "); the points' runner names are `OUT/runs.csv`'s `method` column "
              "(e.g. `" + method_name("naive", 1.25) + "`)."]
    lines += ["", "## The verdicts at matched cost", "",
              f"Δ = A − B at the same budget, P(G*|ζ) over episodes {w}. Rule (fixed before the runs): A is "
              "*below* B when the by-run interval of Δ lies below 0, *above* when above, *not shown* otherwise; "
              "a finding by run whose by-problem interval contains 0 is said to be so. Beside it the paired "
              "cost-ratio difference over the same episodes (a lower P(G*) bought with a longer walk reads as such).",
              "", "| budget | A | B | Δ P(G*) by run (n) | Δ P(G*) by problem (n) | Δ cost ratio, window, by run | "
              "Δ cost ratio, window, by problem | Δ cost ratio, all episodes, by run | reading |",
              "|---|---|---|---|---|---|---|---|---|"]
    for b, rows in res["verdicts"].items():
        for d in rows:
            pr, pp = d["p_true"]["by_run"], d["p_true"]["by_problem"]
            lines.append(f"| {b} | {NAMES[canonical(d['a'])[0]]} | {NAMES[canonical(d['b'])[0]]} | "
                         f"{_iv(pr, signed=True)} ({pr['n']}) | {_iv(pp, signed=True)} ({pp['n']}) | "
                         f"{_iv(d['cost_ratio']['by_run'], signed=True)} | {_iv(d['cost_ratio']['by_problem'], signed=True)} | "
                         f"{_iv(d['cost_ratio_all']['by_run'], signed=True)} | {d['reading']} |")
    lines += ["", "### In words", ""] + [f"- {d['reading']}." for rows in res["verdicts"].values() for d in rows[:3]]
    lines += pairing_text(res["pairing"])
    if res.get("reused"):
        by: dict = {}
        for r in res["reused"]:
            by.setdefault((r["method"], r["as"], r["source"]), []).append(r)
        lines += ["", "## Runs reused from other sources", ""]
        lines += [f"- `{m}` as `{a}` from `{s}`: {len(v)} runs" for (m, a, s), v in sorted(by.items())]
    if res.get("missing"):
        lines += ["", f"## Grid runs without a finished run ({len(res['missing'])})", "",
                  ", ".join(f"{m} {p} seed {s}" for m, p, s in res["missing"][:60])
                  + (" …" if len(res["missing"]) > 60 else "")]
    return "\n".join(lines) + "\n"


#: The study's colours, from the project's one palette (dpp.game.palette: Figure 5's frozen blue, naive
#: orange, DeMP green); the anticipating agent and the static planners take colours no named method uses.
COLOURS = {"frozen": method_colour("frozen"), "naive": method_colour("naive:profile=adaptive"),
           "demp": method_colour("demp:profile=adaptive:meta_query=next"), "anticipate": "#17becf", "static": "black"}


def plot_learning_frontier(res: dict, path, intervals: str = "run") -> Path:
    """Draw the frontier: P(G*|ζ) over the window (y) against the cost ratio over it (x), one point per
    (method, budget) with 95 % t intervals on both axes (``intervals``: ``"run"`` or ``"problem"``), a line
    through each learner's budgets (frozen dashed), the static methods as labelled squares; saved as PNG.

    Parameters
    ----------
    res : dict
        Of :func:`frontier`.
    path : path-like
        The PNG file (its folder must exist).
    intervals : {"run", "problem"}
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if intervals not in ("run", "problem"):
        raise DPPError(f"intervals is 'run' or 'problem', got {intervals!r}")
    suffix = "" if intervals == "run" else "_by_problem"
    fig = Figure(figsize=(7.4, 5.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()

    def bars(pt):
        y, x = pt["p_true" + suffix], pt["cost_ratio" + suffix]
        return (x["mean"], y["mean"], [[x["mean"] - x["ci_lo"]], [x["ci_hi"] - x["mean"]]],
                [[y["mean"] - y["ci_lo"]], [y["ci_hi"] - y["mean"]]])

    drawn = False
    for k in LEARNERS:
        pts = [pt for pt in res["points"] if pt["learner"] == k and pt["runs"]]
        if not pts:
            continue
        drawn = True
        xs, ys = [], []
        for pt in pts:
            x, y, xe, ye = bars(pt)
            ax.errorbar([x], [y], xerr=xe, yerr=ye, fmt="o", color=COLOURS[k], capsize=3, ms=5, lw=1)
            ax.annotate(_budget_text(pt["budget"]), (x, y), textcoords="offset points", xytext=(4, -10), fontsize=7,
                        color=COLOURS[k])
            xs.append(x)
            ys.append(y)
        n = max(pt["runs"] for pt in pts)
        ax.plot(xs, ys, "--" if k == "frozen" else "-", color=COLOURS[k], lw=1.4,
                label=f"{NAMES[k]} at budgets {', '.join(_budget_text(pt['budget']) for pt in pts)} (≤ {n} runs)")
    statics = [pt for pt in res["points"] if pt["budget"] is None and pt["runs"]]
    for pt in statics:
        drawn = True
        x, y, xe, ye = bars(pt)
        ax.errorbar([x], [y], xerr=xe, yerr=ye, fmt="s", color=COLOURS["static"], capsize=3, ms=6, lw=1)
        ax.annotate(pt["method"], (x, y), textcoords="offset points", xytext=(5, 4), fontsize=8)
    if statics:
        ax.plot([], [], "s", color=COLOURS["static"], label="static methods (own cost)")
    for b in res["budgets"]:
        ax.axvline(b, color="0.88", lw=0.8, zorder=0)
    if not drawn:
        ax.text(0.5, 0.5, "no finished runs", ha="center", va="center", transform=ax.transAxes)
    w = res["window"]
    ax.set_xlabel(f"cost ratio (walked / optimal cost), mean over episodes {w}")
    ax.set_ylabel(f"P(G*|ζ), mean over episodes {w}")
    ax.set_title(f"{res.get('suite', '')}: the frontier against the learning observer; 95 % t intervals "
                 f"{'over runs' if intervals == 'run' else 'over problems'}", fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="best")
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path


def _grid_cells(suite: str, problems, seeds) -> tuple[list[str], list[int]]:
    from dpp.suites import suite_problems

    names = list(suite_problems(suite))
    if problems:
        bad = [p for p in problems if p not in names]
        if bad:
            raise DPPError(f"{', '.join(bad)} not in suite {suite!r}; its problems are {', '.join(names)}")
        names = [p for p in names if p in problems]
    seeds = list(range(seeds)) if isinstance(seeds, int) else list(seeds)
    return names, seeds


def run_grid(out: Path, suite: str, budgets, seeds, episodes: int, problems=None, static=STATIC,
             observer: str = "lstm", workers: int | None = None, reuse: dict | None = None,
             observers_from=None, extend: bool = False, log=None, progress: bool = False,
             learners=tuple(LEARNERS)) -> list[dict]:
    """Run (or resume) the study's grid into ``out/runs/<stage>`` (:func:`stages`), every stage on the
    pretrained observers of ``out/observers``, with the runner's :func:`dpp.game.experiment.run_experiment`.

    Parameters
    ----------
    out : Path
        The study's folder.
    suite : str
    budgets : sequence of float
    seeds : int or list of int
        ``N`` (seeds 0..N-1) or the seeds.
    episodes : int
    problems : list of str, optional
        Of the suite (default all).
    static : sequence of str
    learners : sequence of str
        Keys of :data:`LEARNERS` (default all four).
    observer : str
        The learned observer (``lstm``; ``lstm-quick`` for tests).
    workers : int, optional
        The runner's local workers (0: in this process).
    reuse : dict, optional
        Runs of other sources under canonical names (:func:`collect`): a method whose every (problem, seed)
        is there, each run naming its observer's weights, is not run; nor is a problem whose every run of
        the stage's other methods is there (a stage cut short goes on from the ``runs.csv`` its report
        wrote).
    observers_from : path, optional
        The runner's ``observers_from`` (pretrained observers of another experiment), for the first stage.
    extend : bool
        The runner's ``extend`` (grow a stage folder of another grid on purpose).
    log, progress
        The runner's.

    Returns
    -------
    list of dict
        Per stage ``{"stage", "methods", "skipped_as_reused", "runs", "runs_skipped", "runs_failed"}``, and
        ``"problems_skipped_as_reused"`` where some problems were.
    """
    from dpp.game.experiment import ExperimentConfig, run_experiment

    names, seed_list = _grid_cells(suite, problems, seeds)
    cells = {(p, s) for p in names for s in seed_list}
    # reused only where every run names its observer's weights: a run without them pairs by configuration
    # only, which on another machine or torch is another observer (results/reproducibility)
    known = {} if not reuse else {k: r for k, r in reuse.items() if r.get("observer_weights_sha256")}
    (out / "runs").mkdir(parents=True, exist_ok=True)
    done = []
    first = True
    for stage, methods in stages(budgets, static, learners):
        have = {m for m in methods if cells <= {(p, s) for (mm, p, s) in known if mm == _key(*canonical(m))}}
        todo = [m for m in methods if m not in have]
        # and the problems whose every run of the remaining methods is reused: the runner works problem by
        # problem, so a stage cut short (its records lost with the machine) goes on from its runs.csv
        reused_problems = [p for p in names if todo and all((_key(*canonical(m)), p, s) in known
                                                            for m in todo for s in seed_list)]
        todo_problems = [p for p in names if p not in reused_problems]
        entry = {"stage": stage, "methods": todo, "skipped_as_reused": sorted(have)}
        if reused_problems:
            entry["problems_skipped_as_reused"] = reused_problems
        if todo and todo_problems:
            if log:
                log(f"stage {stage}: {', '.join(todo)}" + (f" (reused: {', '.join(sorted(have))})" if have else "")
                    + (f" (problems reused: {', '.join(reused_problems)})" if reused_problems else ""))
            res = run_experiment(suite, todo, seed_list, episodes, out / "runs" / stage, problems=todo_problems,
                                 config=ExperimentConfig(observer=observer), workers=workers, cache_dir=out,
                                 observers_from=observers_from if first else None, extend=extend, log=log,
                                 progress=progress)
            first = False
            entry.update(runs=res.runs, runs_skipped=res.runs_skipped, runs_failed=res.runs_failed)
        done.append(entry)
    return done


def _sources(experiments=(), csvs=()) -> list[dict]:
    """The runs of other experiment folders and ``runs.csv`` files, one dict each.

    Raises
    ------
    DPPError
        A folder without ``index.json`` or a missing CSV.
    """
    for e in experiments:
        if not (Path(e) / "index.json").is_file():
            raise DPPError(f"{e} is not an experiment folder (no index.json); give the folder the runner wrote")
    for c in csvs:
        if not Path(c).is_file():
            raise DPPError(f"{c}: no such runs.csv")
    return [runs_from_experiment(Path(e)) for e in experiments] + [runs_from_csv(Path(c)) for c in csvs]


def _own_runs(out: Path) -> list[dict]:
    return [runs_from_experiment(d) for d in sorted((out / "runs").glob("*")) if (d / "index.json").is_file()]


def report(out: Path, suite: str, budgets=BUDGETS, static=STATIC, window: str = WINDOW, experiments=(), csvs=(),
           problems=None, seeds=None, allow_mixed: bool = False, intervals: str = "run",
           learners=tuple(LEARNERS)) -> dict:
    """Read the study's runs and the other sources, and write ``out/frontier.md``, ``.json``, ``.png`` and
    ``out/runs.csv`` (the runs used).

    Returns
    -------
    dict
        Of :func:`frontier`, with ``suite``, ``sources``, ``reused`` and ``missing`` (the grid runs without a
        finished run when ``problems`` and ``seeds`` are given).
    """
    extra = _sources(experiments, csvs)
    runs, reused = collect(_own_runs(out), extra)
    wanted = set(static) | {method_name(k, b) for b in budgets for k in LEARNERS if k in learners}
    runs = {k: r for k, r in runs.items() if k[0] in wanted}  # another method never stops the pairing
    reused = [r for r in reused if r["as"] in wanted]
    res = frontier(runs, budgets, static, window, allow_mixed, learners)
    res["suite"] = suite
    res["sources"] = [str(out / "runs")] + [str(e) for e in experiments] + [str(c) for c in csvs]
    res["reused"] = reused
    if problems is not None and seeds is not None:
        names, seed_list = _grid_cells(suite, problems, seeds)
        methods = list(static) + [method_name(k, b) for b in budgets for k in LEARNERS if k in learners]
        res["missing"] = [[m, p, s] for m in methods for p in names for s in seed_list if (m, p, s) not in runs]
    out.mkdir(parents=True, exist_ok=True)
    write_runs_csv(runs, out / "runs.csv")  # every run used, under the study's names (readable by --runs)
    (out / "frontier.md").write_text(markdown(res))
    clean = json.loads(json.dumps(res, default=lambda o: None))
    (out / "frontier.json").write_text(json.dumps(clean, indent=1) + "\n")
    plot_learning_frontier(res, out / "frontier.png", intervals)
    return res


def _floats(text: str, what: str) -> list[float]:
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise DPPError(f"{what} is a comma-separated list of numbers, got {text!r}") from None
    if not vals or any(not (math.isfinite(v) and v >= 1.0) for v in vals):
        raise DPPError(f"{what} are cost ratios >= 1 (e.g. 1.1,1.25,1.5,2.0), got {text!r}")
    return vals


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dpp study learning_frontier", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--out", required=True, type=Path, help="the study's folder (runs under OUT/runs, observers under OUT/observers)")
    ap.add_argument("--run", action="store_true", help="run (or resume) the grid first, then the report")
    ap.add_argument("--tables-only", action="store_true", help="only the report, from the finished runs (the default without --run)")
    ap.add_argument("--suite", default="drl-49")
    ap.add_argument("--problems", default=None, help="comma-separated problems of the suite (default all)")
    ap.add_argument("--budgets", default=",".join(_budget_text(b) for b in BUDGETS), help="comma-separated budgets (cost ratios)")
    ap.add_argument("--static", default=",".join(STATIC), help="the static methods, comma-separated ('' for none)")
    ap.add_argument("--learners", default=",".join(LEARNERS), help=f"of {', '.join(LEARNERS)} (default all)")
    ap.add_argument("--seeds", default="3", help="N (seeds 0..N-1) or a comma-separated list")
    ap.add_argument("--episodes", type=int, default=400)
    ap.add_argument("--window", default=WINDOW, help="the episodes of the question, FIRST-LAST (default 351-400)")
    ap.add_argument("--observer", default="lstm", help="the learned observer of the runs (default lstm)")
    ap.add_argument("--workers", type=int, default=None, help="the runner's local workers (0: in this process)")
    ap.add_argument("--observers-from", default=None, metavar="PATH",
                    help="pretrained observers of another experiment (folder or bundle) to run against")
    ap.add_argument("--extend", action="store_true", help="grow a stage folder of another grid on purpose (the runner's --extend)")
    ap.add_argument("--experiment", action="append", default=[], metavar="DIR", help="another experiment folder to reuse runs of (repeatable)")
    ap.add_argument("--runs", action="append", default=[], metavar="CSV", help="a runs.csv to reuse runs of (repeatable)")
    ap.add_argument("--intervals", choices=("run", "problem"), default="run", help="the figure's intervals (default over runs)")
    add_pairing_arg(ap)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.run and args.tables_only:
        ap.error("--run and --tables-only exclude each other")
    try:
        budgets = _floats(args.budgets, "--budgets")
        static = [m for m in args.static.split(",") if m.strip()]
        learners = [k for k in args.learners.split(",") if k.strip()]
        stages(budgets, static, learners)  # checks the learners' names
        seeds = [int(s) for s in args.seeds.split(",")] if "," in args.seeds else int(args.seeds)
        problems = [p for p in args.problems.split(",") if p] if args.problems else None
        from .compare import _window

        _window(args.window, args.episodes)
        if args.run:
            reuse, _ = collect([], _sources(args.experiment, args.runs))
            log = None if args.quiet else (lambda s: print(s, file=sys.stderr))
            run_grid(args.out, args.suite, budgets, seeds, args.episodes, problems, static, args.observer,
                     args.workers, reuse, args.observers_from, args.extend, log, progress=not args.quiet,
                     learners=learners)
        res = report(args.out, args.suite, budgets, static, args.window, args.experiment, args.runs, problems,
                     seeds, args.allow_mixed_observers, args.intervals, learners)
    except DPPError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(markdown(res), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
