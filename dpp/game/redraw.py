"""The figures of finished runs, drawn again from their records: an experiment folder, or one or more
RDPP record files (``python -m dpp figures``).

* :func:`experiment_runs` reads an experiment folder's finished runs (``{method: {(problem, seed):
  RunSeries}}`` and, for one problem, every path), the one reader of a folder's records for figures
  (``examples/reproduce.py`` uses it too);
* :func:`run_file_runs` reads record files, grouped by the agent their header names;
* :func:`draw_experiment` and :func:`draw_run_files` draw Figure 5 (a)-(d) (:func:`dpp.game.figures.plot_figure5`)
  and the state-visit heatmaps of one problem's first and last window of episodes (and, for an
  experiment with both the naive adapter and DeMP, the t-SNE of their paths), and return one caption
  per figure: what it shows, what its bands are (:func:`dpp.game.figures.spread_words`) and the data.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable, Sequence

from dpp.builtin_problems import builtin_problem
from dpp.domain import domain_of
from dpp.errors import DPPError

from . import figures as F
from . import path_figures as PF
from .protocol import EpisodeRecord, read_records
from .registry import parse_method

__all__ = ["experiment_runs", "run_file_runs", "draw_experiment", "draw_run_files", "heatmap_window"]


def heatmap_window(episodes: int, window: int | None = None) -> int:
    """Episodes per heatmap window: ``window`` (default 50) but at most half the run (at least 1)."""
    w = 50 if window is None else int(window)
    if w < 1:
        raise DPPError(f"the heatmap window must be at least 1 episode, got {w}")
    return max(1, min(w, episodes // 2 if episodes > 1 else 1))


def experiment_runs(exp_dir: str | os.PathLike, episodes: int | None = None, keep_paths_of: str | None = None,
                    on_run: Callable[[dict, list[EpisodeRecord]], None] | None = None):
    """The finished runs of an experiment folder.

    Parameters
    ----------
    exp_dir : path
        A folder written by :func:`dpp.game.experiment.run_experiment`.
    episodes : int, optional
        ``K``: a run counts when its file holds at least ``K`` episodes (its first ``K`` are used);
        default the folder's own (``experiment.json``).
    keep_paths_of : str, optional
        A problem whose paths to keep, per method and seed (for heatmaps and the t-SNE).
    on_run : callable, optional
        ``on_run(run, records)`` for every finished run (``run``: problem, method, seed, path).

    Returns
    -------
    (series, paths, left_out)
        ``{method: {(problem, seed): RunSeries}}``, ``{method: {seed: [Trajectory]}}`` of
        ``keep_paths_of``, and the run ids left out as unfinished.
    """
    from .experiment import read_experiment

    exp = read_experiment(exp_dir)
    k = int(episodes if episodes is not None else exp["experiment"].get("invocation", {}).get("episodes", 0))
    series: dict[str, dict] = {}
    paths: dict[str, dict] = {}
    left_out: list[str] = []
    for run in exp["runs"]:
        p = Path(run["path"])
        recs = read_records(p)[1][:k] if p.is_file() else []
        if not recs or len(recs) < k:
            left_out.append(f"{run['problem']}|{run['method']}|{run['seed']}")
            continue  # not finished (a failed or interrupted run): left out of the figures
        series.setdefault(run["method"], {})[(run["problem"], run["seed"])] = F.RunSeries.from_records(recs)
        if on_run is not None:
            on_run(run, recs)
        if run["problem"] == keep_paths_of:
            paths.setdefault(run["method"], {})[run["seed"]] = [r.trajectory for r in recs]
    return series, paths, left_out


def run_file_runs(files: Iterable[str | os.PathLike]) -> tuple[dict[str, dict[tuple, list[EpisodeRecord]]], dict]:
    """Record files grouped by the agent their header names: ``({agent: {(problem, seed, file): records}},
    {"problems": [...], "observers": [...], "episodes": [...]})``.

    Raises
    ------
    DPPError
        A file that is missing, holds no RDPP header, or no episode.
    """
    runs: dict[str, dict] = {}
    problems, observers, lengths = [], [], []
    for f in files:
        p = Path(f)
        if not p.is_file():
            raise DPPError(f"{p}: no such record file")
        header, recs = read_records(p)
        if not header or header.get("type") != "header":
            raise DPPError(f"{p} is not an RDPP record file (no header line)")
        if not recs:
            raise DPPError(f"{p} holds no finished episode")
        agent = str(header.get("agent", p.stem))
        problem = str(header.get("problem", {}).get("name") if isinstance(header.get("problem"), dict)
                      else header.get("problem", "?"))
        runs.setdefault(agent, {})[(problem, header.get("seed"), p.name)] = recs
        problems.append(problem)
        observers.append(str(header.get("observer", "?")))
        lengths.append(len(recs))
    return runs, {"problems": list(dict.fromkeys(problems)), "observers": list(dict.fromkeys(observers)),
                  "episodes": lengths}


_FIG5_WHAT = (
    "P(G*|ζ) of every episode (moving average over {smooth} episodes; ζ the observed prefix)",
    "P(G*|ζ) along the last episode's path against the fraction of the path observed (the observer before its "
    "last update)",
    "path cost / optimal cost, mean per episode of each run",
    "steps after the last deceptive point (LDP), mean per episode of each run",
)


def _figure5(series: dict, out: Path, title: str, smooth: int, prefix: str, note: str, data: str, grid_words: str,
             labels: dict | None = None) -> list[dict]:
    n = max((len(v) for v in series.values()), default=0)
    files = F.plot_figure5(series, out, title=title, smooth=smooth, unit="run", prefix=prefix, note=note,
                           labels=labels)
    return [{"file": f.name, "figure": "Figure 5", "shows": what.format(smooth=smooth),
             "bands": F.spread_words(n, "run", kind, grid_words), "data": data}
            for f, what, kind in zip(files, _FIG5_WHAT, ("bands", "bands", "error bars", "error bars"))]


def _heatmaps(problem_name: str, paths: dict[str, dict], k: int, window: int, out: Path, note: str,
              labels: dict | None = None) -> dict:
    problem = builtin_problem(problem_name)
    a, b = f"episodes 1-{window}", f"episodes {k - window + 1}-{k}"
    windows = {m: {a: [t for s in sorted(by) for t in by[s][:window]], b: [t for s in sorted(by) for t in by[s][k - window:k]]}
               for m, by in paths.items()}
    f = PF.plot_visit_heatmaps(problem.grid, problem.goals, problem.true_goal, problem.start, windows,
                              out / "heatmap_visits.png",
                              title=f"{problem_name}: cells visited in the first and the last {window} episodes ({note})",
                              labels=labels)
    return {"file": f.name, "figure": "state-visit heatmaps",
            "shows": f"per method (columns), the share of the paths of episodes 1-{window} (top) and {k - window + 1}-{k} "
                     f"(bottom) that visit each cell, over every run on {problem_name}; the window's last path dashed",
            "bands": "bands: none (a share per cell)", "data": note}


def draw_experiment(exp_dir: str | os.PathLike | Sequence[str | os.PathLike], out_dir: str | os.PathLike,
                    smooth: int = 10, window: int | None = None, methods: Sequence[str] | None = None,
                    labels: dict[str, str] | None = None) -> tuple[list[dict], list[str]]:
    """Draw the figures of the finished runs of one experiment folder, or of several folders of one suite
    pooled, into ``out_dir`` (an existing folder).

    Parameters
    ----------
    exp_dir : path or sequence of paths
        Folders written by :func:`dpp.game.experiment.run_experiment`. Several folders are pooled run by
        run (a grid split over two runners, say): they must share the suite, the episodes and the
        observer; a (method, problem, seed) run finished in two folders is taken from the first (noted).
    out_dir : path
        An existing folder.
    smooth : int
        Moving average of Figure 5 (a), in episodes.
    window : int, optional
        Episodes of the heatmaps' first and last window (default 50, at most half a run).
    methods : sequence of str, optional
        The methods to draw, in this order (default: every method of the folders' invocations).
    labels : dict, optional
        Legend label per method (default the method's name).

    Returns
    -------
    (captions, notes)
        One caption per PNG, and notes on what was left out.

    Raises
    ------
    DPPError
        A folder holds no experiment, the folders differ in suite, episodes or observer, a method asked
        for has no finished run, a label names a method not drawn, or no run is finished.
    """
    from .experiment import read_experiment

    dirs = [exp_dir] if isinstance(exp_dir, (str, os.PathLike)) else list(exp_dir)
    if not dirs:
        raise DPPError("no experiment folder given")
    exps = [read_experiment(d) for d in dirs]
    invs = [e["experiment"].get("invocation", {}) for e in exps]
    observers = [e["experiment"].get("config", {}).get("observer", "?") for e in exps]
    for what, values in (("suite", [i.get("suite", "?") for i in invs]),
                         ("episodes", [int(i.get("episodes", 0)) for i in invs]), ("observer", observers)):
        if len(set(values)) > 1:
            raise DPPError(f"the experiment folders differ in their {what} ({', '.join(map(str, values))}); "
                           f"pool only folders of one grid, draw the others separately")
    k, suite, observer = int(invs[0].get("episodes", 0)), invs[0].get("suite", "?"), observers[0]
    problems = list(dict.fromkeys(p for i in invs for p in i.get("problems", [])))
    seeds = sorted({s for i in invs for s in i.get("seeds", [])})
    first = problems[0] if problems else None
    series: dict[str, dict] = {}
    paths: dict[str, dict] = {}
    left_out: list[str] = []
    twice: list[str] = []
    for d in dirs:
        ser, pth, lo = experiment_runs(d, k, keep_paths_of=first)
        for m, runs in ser.items():
            for key, run in runs.items():
                if key in series.get(m, {}):
                    twice.append(m)
                    continue
                series.setdefault(m, {})[key] = run
                if key[0] == first and key[1] in pth.get(m, {}):
                    paths.setdefault(m, {})[key[1]] = pth[m][key[1]]
        left_out += lo
    if not series:
        n = sum(len(e["runs"]) for e in exps)
        raise DPPError(f"{', '.join(map(str, dirs))} hold(s) no finished run yet (of {n}); rerun the experiment first")
    if methods is not None:
        missing = [m for m in methods if m not in series]
        if missing:
            raise DPPError(f"no finished run of {', '.join(missing)}; the folder(s) hold {', '.join(series)}")
        order = list(methods)
    else:
        order = [m for m in dict.fromkeys(m for i in invs for m in i.get("methods", [])) if m in series]
        order += [m for m in series if m not in order]
    unknown = [m for m in (labels or {}) if m not in order]
    if unknown:
        raise DPPError(f"a label for {', '.join(unknown)}, which is not drawn; the drawn methods: {', '.join(order)}")
    series = {m: series[m] for m in order}
    paths = {m: paths[m] for m in order if m in paths}
    done = {f"{p}|{m}|{s}" for m, runs in series.items() for (p, s) in runs}
    # unfinished runs of the drawn methods, unless another folder finished them
    left_out = list(dict.fromkeys(r for r in left_out if r.split("|")[1] in series and r not in done))
    twice = [m for m in twice if m in series]
    labels = {m: (labels or {}).get(m, m) for m in order}
    out = Path(out_dir)
    where = ", ".join(map(str, dirs)) if len(dirs) > 1 else None
    data = (f"suite {suite}: {', '.join(problems)}; {k} episodes; methods {', '.join(series)}; observer {observer}"
            + (f"; pooled from {where}" if where else ""))
    captions = _figure5(series, out, suite, smooth, f"{suite}_", f"observer: {observer}", data,
                        f"{len(problems)} problem(s) × {len(seeds)} seed(s)", labels)
    notes = [f"{len(left_out)} unfinished run(s) left out: {', '.join(left_out[:5])}" + (" ..." if len(left_out) > 5 else "")
             ] if left_out else []
    if twice:
        notes.append(f"{len(twice)} run(s) finished in more than one folder: each taken from the first folder given")
    first_problem = builtin_problem(first) if paths else None
    domain = domain_of(first_problem) if paths else None
    if paths:  # walks read from records, made whole for drawing (a graph walk gets its graph)
        paths = {m: {s: [domain.bind_walk(first_problem, t) for t in ts] for s, ts in by.items()} for m, by in paths.items()}
    if paths and k >= 2 and domain.has_raster:
        w = heatmap_window(k, window)
        captions.append(_heatmaps(first, paths, k, w, out, f"every seed; observer {observer}", labels))
    elif paths and k >= 2:
        notes.append(f"the visit heatmap is left out: {first} has no raster map ({domain.name} domain)")
    # the t-SNE contrasts the naive adapter's paths with DeMP's (the paper's clustering claim): the first
    # drawn method of each family (DeMP's beta = 0 control is not DeMP)
    parsed = {m: parse_method(m) for m in paths}
    naive = next((m for m in paths if parsed[m][0] == "naive" and 0 in paths[m]), None)
    demp = next((m for m in paths if parsed[m][0] == "demp" and float(parsed[m][1].get("beta", 1.0)) != 0.0
                 and 0 in paths[m]), None)
    if naive and demp:
        f = PF.plot_tsne({m: paths[m][0] for m in (naive, demp)}, domain.drawing_shape(first_problem), out / "tsne_paths.png", 16,
                        seed=0, title=f"{first}, seed 0, {k} episodes each", labels=labels)
        captions.append({"file": f.name, "figure": "t-SNE of path features",
                         "shows": f"every path of the naive agent ({naive}) and of DeMP ({demp}) on {first}, seed 0, "
                                  f"encoded by 16 waypoints along its length, one seeded t-SNE; colour = episode",
                         "bands": "bands: none", "data": f"observer {observer}"})
    return captions, notes


def draw_run_files(files: Sequence[str | os.PathLike], out_dir: str | os.PathLike, smooth: int = 10,
                   window: int | None = None) -> tuple[list[dict], list[str]]:
    """Draw the figures of RDPP record files into ``out_dir`` (an existing folder): Figure 5 with one
    curve per agent (the files of one agent are its runs: seeds, problems), and the heatmaps when every
    file is on one built-in problem.  Returns ``(captions, notes)``.

    Raises
    ------
    DPPError
        A file that is not a record file or holds no episode.
    """
    runs, info = run_file_runs(files)
    k = min(info["episodes"])
    notes = []
    if len(set(info["episodes"])) > 1:
        notes.append(f"the runs hold {min(info['episodes'])}-{max(info['episodes'])} episodes; panels (c) and (d) "
                     f"average each run's own, panel (a) runs to the shortest")
    out = Path(out_dir)
    title = ", ".join(info["problems"]) if len(info["problems"]) <= 3 else f"{len(info['problems'])} problems"
    data = (f"{len(files)} record file(s): agents {', '.join(runs)}; problems {', '.join(info['problems'])}; "
            f"observer {', '.join(info['observers'])}")
    n = max(len(v) for v in runs.values())
    captions = _figure5(runs, out, title, smooth, "", f"observer: {', '.join(info['observers'])}", data,
                        f"{n} record file(s) per agent at most")
    if len(info["problems"]) == 1 and k >= 2:
        try:
            builtin_problem(info["problems"][0])
        except DPPError:
            notes.append(f"no heatmaps: {info['problems'][0]!r} is not a built-in problem")
        else:
            paths = {m: {i: [r.trajectory for r in recs[:k]] for i, recs in enumerate(by.values())}
                     for m, by in runs.items()}
            captions.append(_heatmaps(info["problems"][0], paths, k, heatmap_window(k, window), out,
                                      f"every file; observer {', '.join(info['observers'])}"))
    return captions, notes
