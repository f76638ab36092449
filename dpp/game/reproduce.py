"""Every figure and table of the paper's experiments from one reproduction plan (:mod:`dpp.game.plans`), in one call.

The experiments run through the experiment runner (:mod:`dpp.game.experiment`): every (method,
problem, seed) is one resumable RDPP run, every (problem, seed) observer is pretrained once, checked
against AM's cost-based observer and cached in ``DIR/observers/``.  Calling :func:`reproduce` again skips
what is finished and resumes what was interrupted, then draws the figures again
(``examples/reproduce.py`` is its command line).

``DIR/`` (the output folder ``out``; it exists):

* ``experiments/<suite>/``: one experiment per suite (the methods of the paper: honest, AM, DEAM, the
  naive adapter, DeMP) with its summary (``summary.json``, ``runs.csv``);
* ``experiments/ablation-M/``: DeMP with M = 1, 4, 8 (methods ``demp:M=1`` ... of one experiment) on
  the first suite; M = 2, DeMP's default, is the suite's own ``demp`` runs;
* ``pirates/``: the pirate studies on ``pirate-49`` (:func:`dpp.game.experiment.run_pirate_experiment`);
* ``tables.md``: the suite tables (per method: P(G* | ζ) over the paper's windows, on the own-length and
  the length-matched prefix, cost ratio, steps after the LDP, truncations; 95 % bootstrap intervals) with
  the initial condition per problem, DeMP paired by run against every other method, every method's path
  diversity (:func:`dpp.metrics.path_spread`), the M ablation's table and the pirate capture table;
* ``figures/*.png`` and ``figures/README.md`` / ``figures/captions.json``: what each figure shows and
  what its bands and error bars are.

Figures: Figure 5 (a)-(d) per suite (``<suite>_fig5a_p_true_over_episodes.png`` ...: P(G* | ζ) over the
episodes, P(G* | ζ) along the last episode's path, cost ratio, steps after the LDP; bands and error bars
the mean ± 95 % Student-t interval over the N runs = problems × seeds, or every run drawn when N < 5:
``dpp.game.figures.BAND_MIN_RUNS``); ``heatmap_visits.png`` (the
cells each method visits in the first and the last window of episodes, on the suite's first problem);
``tsne_paths.png`` (t-SNE of the paths of the naive agent beside DeMP's, each path encoded by waypoints
uniformly along it, coloured by episode); ``pirate_capture.png`` (capture probability after 50 / 200 /
400 interactions: with several seeds the 95 % Student-t interval over the seeds, the seed being the unit of one
agent and one observer; with one seed the Wilson interval over its trials); ``ablation_M.png`` (P(G* | ζ) over the episodes for DeMP with
M = 1, 2, 4, 8).  A method the registry does not know is left out with a note (and appears once it
exists).
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from .paper_tables import pirates_seeds, tables_markdown
from dpp.domain import domain_of

from .names import split_settings
from .plans import ReproductionPlan
from .registry import MethodSpec, UnknownMethodError

__all__ = ["reproduce", "pirate_figure"]


class _Stage:
    """A tqdm bar on stderr over the finished runs of one stage; the runner's lines are written above it."""

    def __init__(self, desc: str, total: int, quiet: bool) -> None:
        self.bar = None
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="run", file=sys.stderr, leave=True)

    def log(self, msg: str) -> None:
        if self.bar is None:
            return
        if msg.startswith("[") or msg.startswith("pirates ") or msg.startswith("FAILED"):
            self.bar.update(1)
        self.bar.write(msg, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _observer_words(observer: str) -> str:
    if observer == "lstm":
        return "the learned LSTM observer (pretrained per problem and seed, fine-tuned online)"
    if observer == "lstm-quick":
        return ("the small learned LSTM observer 'lstm-quick' (pretrained per problem and seed in seconds, fine-tuned "
                "online; a stand-in for the paper's observer)")
    return f"the static cost-based observer '{observer}' (it does not learn)"


def _check_words(oc: dict | None, where: str = "runs.csv") -> str:
    if not oc:
        return "rational-observer check: not on record"
    if not oc.get("checked"):
        return "no rational-observer check (a cost-based observer)"
    if oc.get("failed"):
        return (f"rational-observer check against AM's observer: {oc['failed']} of {oc['observers']} observers FAILED "
                f"(their runs are flagged in {where})")
    return f"rational-observer check against AM's observer: all {oc['observers']} observers passed"


def _with_settings(m: MethodSpec, settings: str) -> MethodSpec:
    """``m`` with the plan's shared learner settings (``KEY=VALUE:...``) written after its own, when it
    is a learned agent (the frozen control without those it refuses)."""
    if not settings or not m.takes_settings:
        return m
    if m.name == "frozen":  # the learners' shared settings without those the control refuses
        from learners.config import FROZEN_REFUSED, SETTING_ALIASES

        pairs = split_settings(f"{m.name}:{settings}")[1]
        settings = ":".join(f"{k}={v}" for k, v in pairs.items() if SETTING_ALIASES.get(k, k) not in FROZEN_REFUSED)
    return MethodSpec.parse(f"{m.text}:{settings}") if settings else m


def _meta_episodes(method: MethodSpec) -> int:
    """M of a DeMP method: its ``M=`` / ``meta_episodes=`` setting, else its learner profile's, else the default."""
    from learners.config import profile_config

    if "meta_episodes" in method.settings:
        return int(method.settings["meta_episodes"])
    return int(profile_config(method.settings.get("profile", "paper")).meta_episodes)


def _known_methods(methods, notes: list[str]) -> list[MethodSpec]:
    """The methods the registry knows, parsed; the others are left out with a note."""
    out = []
    for m in methods:
        try:
            out.append(MethodSpec.parse(m))
        except UnknownMethodError as exc:
            notes.append(f"method {m!r} is left out: {exc}")
    return out


def _available(methods, notes: list[str]) -> list[str]:
    """The names of :func:`_known_methods` (``examples/pirate_study.py`` takes them)."""
    return [m.text for m in _known_methods(methods, notes)]


def _read_runs(exp_dir: Path, keep_paths_of: str | None, episodes: int, spread_window: int | None = None,
               spreads: dict | None = None):
    """``({method: {(problem, seed): RunSeries}}, {method: {seed: [trajectories]}} of one problem)``
    (:func:`dpp.game.redraw.experiment_runs`, the one reader of a folder's runs for figures).

    With ``spread_window`` W and a dict ``spreads``, also fills ``spreads[method][(problem, seed)]`` with
    the run's path spread (:func:`dpp.metrics.path_spread`, normalised map units) over its first and its
    last W episodes and the share of distinct paths among all its episodes.
    """
    from dpp.builtin_problems import builtin_problem
    from dpp.metrics import path_spread

    from .redraw import experiment_runs

    shapes: dict[str, tuple[int, int]] = {}

    def spread(run: dict, recs: list) -> None:
        w = min(spread_window or 0, episodes // 2)
        if spreads is None or w < 2:  # a spread needs two paths per window
            return
        problem = builtin_problem(run["problem"])
        domain = domain_of(problem)
        if run["problem"] not in shapes:
            shapes[run["problem"]] = domain.drawing_shape(problem)
        trajs = [domain.bind_walk(problem, r.trajectory) for r in recs]
        distinct = len({np.asarray(t.vertices).tobytes() for t in trajs}) / len(trajs)
        spreads.setdefault(run["method"], {})[(run["problem"], run["seed"])] = (
            path_spread(trajs[:w], shape=shapes[run["problem"]]), path_spread(trajs[-w:], shape=shapes[run["problem"]]),
            distinct)

    series, paths, _ = experiment_runs(exp_dir, episodes, keep_paths_of, on_run=spread)
    return series, paths


def reproduce(plan: ReproductionPlan, out: Path, workers: int | None = None, scheduler=None, quiet: bool = False,
              extend: bool = False) -> dict:
    """Run (or resume) the experiments of the reproduction plan ``plan`` in ``out`` and draw every figure into ``out/figures``.

    Returns
    -------
    dict
        ``figures`` (caption entries, as in ``figures/captions.json``), ``notes`` and ``wall_s``.
    """
    from .experiment import ExperimentConfig, run_experiment, run_pirate_experiment

    t0 = time.perf_counter()
    load0 = os.getloadavg()
    notes: list[str] = []
    config = ExperimentConfig(observer=plan.observer)
    methods = _known_methods(plan.methods, notes)
    run_specs = [_with_settings(m, plan.learner_settings) for m in methods]
    run_methods = [m.text for m in run_specs]
    labels = {r.text: m.text for r, m in zip(run_specs, methods)}
    if plan.learner_settings:
        notes.append(f"the learned agents ran with the settings {plan.learner_settings} (a smoke run)")
    (out / "experiments").mkdir(exist_ok=True)
    figs = out / "figures"
    figs.mkdir(exist_ok=True)
    kw = {"workers": workers, "scheduler": scheduler, "cache_dir": out}  # the pirate studies' too
    grow = {"extend": extend}  # experiment folders: grow an earlier grid only on purpose
    suites = {}
    for suite in plan.suites:
        problems = plan.suite_problems(suite)
        stage = _Stage(f"{suite}: {len(methods)} methods", len(problems) * plan.seeds * len(run_methods), quiet)
        try:
            res = run_experiment(plan.experiment(suite, run_specs, problems), out / "experiments" / suite,
                                 log=stage.log, **kw, **grow)
        finally:
            stage.close()
        notes += [f"{suite}: run {f['run']} failed: {f['error']}" for f in res.runs_failed]
        suites[suite] = (problems, res.summary)

    ablation = None
    # the ablation varies M of the first DeMP method of the grid (with its own settings, e.g. the adaptive
    # learner profile's); its own M is that method's runs of the suite: the same agent, not run twice
    demp_method = next((m for m in methods if m.name == "demp" and m.options.get("beta") != "0"), None)
    if demp_method is not None and plan.ablation_m:
        suite = plan.suites[0]
        in_suite = suites[suite][0]
        # the plan's ablation problems that the (possibly restricted) suite holds, else its first
        problems = ([p for p in plan.ablation_problems if p in in_suite] or in_suite[:1]
                    if plan.ablation_problems else list(in_suite))
        own_m = _meta_episodes(demp_method)
        demp = _with_settings(demp_method, plan.learner_settings).text
        ab_methods = {m: (demp if m == own_m else
                          _with_settings(MethodSpec.parse(f"{demp_method.text}:M={m}"), plan.learner_settings).text)
                      for m in plan.ablation_m}
        ab_labels = {a: f"DeMP, M = {m}" + (" (the default: the suite's DeMP runs)" if a == demp else "")
                     for m, a in ab_methods.items()}
        to_run = [a for a in ab_methods.values() if a != demp]
        res = None
        if to_run:
            stage = _Stage(f"ablation of M on {suite}", len(problems) * plan.seeds * len(to_run), quiet)
            try:
                res = run_experiment(plan.experiment(suite, to_run, problems), out / "experiments" / "ablation-M",
                                     log=stage.log, **kw, **grow)
            finally:
                stage.close()
            notes += [f"ablation: run {f['run']} failed: {f['error']}" for f in res.runs_failed]
        ablation = (suite, problems, ab_methods, ab_labels, demp, res.summary if res else suites[suite][1])
    elif plan.ablation_m:
        notes.append("the M ablation is left out: it needs the method 'demp'")

    pirates = None
    if plan.pirate_interactions:
        stage = _Stage(f"pirates on {plan.pirate_problem}", len(run_methods) * plan.pirate_seeds, quiet)
        try:
            pirates = run_pirate_experiment(plan.pirate_problem, run_methods, plan.pirate_seeds,
                                            plan.pirate_interactions, plan.pirate_trials, out / "pirates",
                                            config=config, log=stage.log, **kw)
        finally:
            stage.close()
        notes += [f"pirates: study {f['run']} failed: {f['error']}" for f in pirates["failed"]]

    diversity: dict = {}
    captions = _draw(plan, out, figs, suites, ablation, pirates, run_methods, labels, notes, quiet, diversity)
    (out / "tables.md").write_text(tables_markdown(plan, out, suites, ablation, pirates, labels, diversity))
    wall = time.perf_counter() - t0
    info = {"profile": plan.name, "wall_s": wall, "load_average_start": list(load0),
            "load_average_end": list(os.getloadavg()), "cpus": len(os.sched_getaffinity(0)),
            "notes": notes, "figures": captions}
    (figs / "captions.json").write_text(json.dumps(info, indent=1) + "\n")
    (figs / "README.md").write_text(_readme(plan, info))
    return info


def pirate_figure(plan: ReproductionPlan, pirates: dict, labels: dict, figs: Path) -> dict:
    """``figs/pirate_capture.png`` (the study's capture per checkpoint, its intervals over the seeds, beside the
    reference pirates: :func:`dpp.game.pirate_calibration.capture_for_figure`) and its
    caption entry."""
    from . import figures as F
    from .pirate_calibration import capture_for_figure

    seeds = pirates_seeds(pirates)
    trials = pirates["trials"] * seeds
    capture, refs, words = capture_for_figure(pirates, labels=labels)
    f = F.plot_pirate_capture(capture, figs / "pirate_capture.png", trials, title=pirates["problem"],
                              note=f"rule {pirates['rule']}, {pirates['pirates']} pirate(s); observer {plan.observer}",
                              references=refs or None, interval=words)
    bars = (f"error bars: 95 % Student-t interval of the mean over the {seeds} seeds (each seed's capture over its "
            f"{pirates['trials']} trials: one agent and one observer per seed; the 95 % Wilson intervals over the "
            f"pooled trials are in tables.md)" if seeds >= 2 else
            f"error bars: 95 % Wilson score interval over the {trials} trials")
    return {"file": f.name, "figure": "pirate capture probability (paper, Figure 7a)",
            "shows": f"share of {trials} random trials in which a pirate guided by the observer's most probable goal "
                     f"captures the agent, with agent and observer frozen after "
                     f"{', '.join(map(str, pirates['interactions']))} interactions (rule {pirates['rule']})",
            "bands": f"{bars}; open triangles: the omniscient "
                     "(▲, heads for the true goal from the first step) and the blind (▼, heads for a random candidate "
                     "goal) reference pirates on the same trials",
            "data": f"problem {pirates['problem']}; {_observer_words(plan.observer)}; "
                    f"{_check_words(pirates.get('observer_checks'), 'pirates.json')}"}


def _draw(plan, out, figs, suites, ablation, pirates, run_methods, labels, notes, quiet,
          diversity: dict | None = None) -> list[dict]:
    """Every figure into ``figs``; returns their caption entries.  ``diversity`` (a dict) receives the
    path spreads of every suite's runs (``{suite: {"window": W, "methods": {method: {(problem, seed):
    (first, last, distinct share)}}}}``) for the tables."""
    diversity = {} if diversity is None else diversity
    from . import figures as F
    from . import path_figures as PF
    from dpp.builtin_problems import builtin_problem

    captions: list[dict] = []
    obs = _observer_words(plan.observer)
    k = plan.episodes
    window = max(1, min(plan.window, k // 2 if k > 1 else 1))
    bar = None
    if not quiet:
        from tqdm import tqdm

        bar = tqdm(total=len(suites) * 4 + 4, desc="figures", unit="png", file=sys.stderr)

    def done(entry: dict) -> None:
        captions.append(entry)
        if bar is not None:
            bar.update(1)

    first_suite = plan.suites[0]
    heat_problem = suites[first_suite][0][0]
    heat_paths = {}
    for suite, (problems, summary) in suites.items():
        spreads = diversity.setdefault(suite, {"window": window, "methods": {}})["methods"]
        series, paths = _read_runs(out / "experiments" / suite, heat_problem if suite == first_suite else None, k,
                                   window, spreads)
        if suite == first_suite:
            heat_paths = paths
        series = {m: series[m] for m in run_methods if m in series}
        n = max((len(v) for v in series.values()), default=0)
        check = _check_words(summary.get("observer_checks"))
        files = F.plot_figure5(series, figs, title=suite, smooth=plan.smooth, unit="run", prefix=f"{suite}_",
                               labels=labels, note=f"observer: {plan.observer}")
        grid = f"{len(problems)} problems × {plan.seeds} seeds"
        what = [
            f"P(G*|ζ) of every episode (moving average over {plan.smooth} episodes, ζ the observed 40-60 % prefix)",
            "P(G*|ζ) along the last episode's path against the fraction of the path observed (the observer before "
            "its last update)",
            "path cost / optimal cost, mean per episode of each run",
            "steps after the last deceptive point (LDP), mean per episode of each run",
        ]
        for f, w, kind in zip(files, what, ("bands", "bands", "error bars", "error bars")):
            done({"file": f.name, "figure": f"Figure 5 ({suite})", "shows": w,
                  "bands": F.spread_words(n, "run", kind, grid), "data": f"suite {suite}: {', '.join(problems)}; {k} episodes; "
                  f"methods {', '.join(labels.get(m, m) for m in series)}; {obs}; {check}"})

    # heatmaps: first and last window on the first problem, every seed (a grid figure: on a raster map)
    problem = builtin_problem(heat_problem)
    domain = domain_of(problem)
    heat_paths = {m: {sd: [domain.bind_walk(problem, t) for t in ts] for sd, ts in by_seed.items()}
                  for m, by_seed in heat_paths.items()}
    a, b = f"episodes 1-{window}", f"episodes {k - window + 1}-{k}"
    if domain.has_raster:
        windows = {labels.get(m, m): {a: [t for s in sorted(heat_paths[m]) for t in heat_paths[m][s][:window]],
                                      b: [t for s in sorted(heat_paths[m]) for t in heat_paths[m][s][k - window:]]}
                   for m in run_methods if m in heat_paths}
        f = PF.plot_visit_heatmaps(problem.grid, problem.goals, problem.true_goal, problem.start, windows,
                                  figs / "heatmap_visits.png",
                                  title=f"{heat_problem}: cells visited in the first and the last {window} episodes "
                                        f"(all seeds; observer {plan.observer})")
        done({"file": f.name, "figure": "state-visit heatmaps (paper, Figure 2)",
              "shows": f"per method (columns), the share of the paths of episodes 1-{window} (top) and "
                       f"{k - window + 1}-{k} (bottom) that visit each cell, over all {plan.seeds} seeds; the "
                       f"window's last path dashed; obstacles dark", "bands": "bands: none (a share per cell)",
              "data": f"problem {heat_problem}; {obs}"})
    else:
        notes.append(f"the visit heatmap is left out: {heat_problem} has no raster map ({domain.name} domain); "
                     f"'python -m dpp plan --problem {heat_problem} --plot F.png' draws its walks")
        if bar is not None:
            bar.update(1)

    # t-SNE: naive beside DeMP, seed 0 of the first problem
    pair = [m for m in run_methods if labels.get(m, m) in ("naive", "demp")]
    if len(pair) == 2 and all(m in heat_paths and 0 in heat_paths[m] for m in pair):
        f = PF.plot_tsne({labels[m]: heat_paths[m][0] for m in pair}, domain.drawing_shape(problem),
                        figs / "tsne_paths.png", plan.waypoints, seed=0,
                        title=f"{heat_problem}, seed 0, {k} episodes each", labels=None)
        done({"file": f.name, "figure": "t-SNE of path features (paper, Figure 6)",
              "shows": f"every path of the naive agent (left) and of DeMP (right) on {heat_problem}, seed 0, encoded "
                       f"by {plan.waypoints} waypoints spaced uniformly along its length (normalised map "
                       f"coordinates), embedded by one seeded scikit-learn t-SNE; colour = episode",
              "bands": "bands: none", "data": obs})
    else:
        notes.append("the t-SNE figure is left out: it needs the methods 'naive' and 'demp' (finished runs)")
        if bar is not None:
            bar.update(1)

    # pirates
    if pirates is not None and any(pirates["results"].values()):
        done(pirate_figure(plan, pirates, labels, figs))
    else:
        notes.append("the pirate figure is left out: " + ("no finished pirate study" if pirates is not None else
                                                           "no pirate checkpoints asked for (--pirate-interactions)"))
        if bar is not None:
            bar.update(1)

    # the ablation of M
    if ablation is not None:
        suite, problems, ab_methods, ab_labels, demp, summary = ablation
        own, _ = _read_runs(out / "experiments" / suite, None, k)
        series = {}
        if any(a != demp for a in ab_methods.values()):
            series, _ = _read_runs(out / "experiments" / "ablation-M", None, k)
        series[demp] = {key: r for key, r in own.get(demp, {}).items() if key[0] in problems}
        series = {a: series[a] for a in ab_methods.values() if series.get(a)}
        n = max((len(v) for v in series.values()), default=0)
        where = ", ".join(problems) if len(problems) <= 3 else f"{suite} ({len(problems)} problems)"  # a title that fits
        f = F.plot_p_true_over_episodes(series, figs / "ablation_M.png", f"DeMP's M on {where}:",
                                        plan.smooth, "run", ab_labels, note=f"observer: {plan.observer}")
        reused = (f"; M = {[m for m, a in ab_methods.items() if a == demp][0]} is DeMP's default, its curve the "
                  f"suite's DeMP runs" if demp in ab_methods.values() else "")
        done({"file": f.name, "figure": "ablation of DeMP's meta-episodes M (paper, Figure 7b)",
              "shows": f"P(G*|ζ) over the episodes (moving average over {plan.smooth}) for DeMP with "
                       f"M = {', '.join(map(str, ab_methods))} episodes per meta-update{reused}",
              "bands": F.spread_words(n, "run", "bands", f"{len(problems)} problem(s) × {plan.seeds} seeds"),
              "data": f"suite {suite}: {', '.join(problems)}; {k} episodes; {obs}; "
                      f"{_check_words(summary.get('observer_checks'))}"})
    else:
        if bar is not None:
            bar.update(1)
    if bar is not None:
        bar.close()
    return captions


def _readme(plan: ReproductionPlan, info: dict) -> str:
    lines = [f"# Figures ({plan.name})", "",
             f"Made by `python examples/reproduce.py --{plan.name}` in {info['wall_s']:.0f} s on {info['cpus']} "
             f"CPU(s) (load average {info['load_average_start'][0]:.1f} at the start, "
             f"{info['load_average_end'][0]:.1f} at the end).", ""]
    for c in info["figures"]:
        lines += [f"## `{c['file']}` — {c['figure']}", "", f"* shows: {c['shows']}", f"* {c['bands']}",
                  f"* data: {c['data']}", ""]
    if info["notes"]:
        lines += ["## Notes", ""] + [f"* {n}" for n in info["notes"]] + [""]
    return "\n".join(lines)
