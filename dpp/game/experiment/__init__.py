"""The experiment runner: every (method, problem, seed) of a suite as one RDPP run, then a summary.

An experiment (:class:`ExperimentSpec`) is a suite of problems (:mod:`dpp.suites`), a list of agents
(:class:`~dpp.game.registry.MethodSpec`), seeds ``0 .. N-1`` and ``K`` episodes, an observer and the
protocol's settings (:class:`ExperimentConfig`).  Each (method, problem, seed) is one run of the RDPP protocol
(:func:`dpp.game.protocol.run_rdpp`) with its own JSON-lines file.  Within one (problem, seed) every
method faces the same freshly pretrained observer: it is pretrained once (one task per observer), kept
in the observer cache under its content hash (:mod:`observers.cache`) and loaded afresh by each run.

Output folder ``DIR``
---------------------
``experiment.json``
    The experiment's spec (:class:`ExperimentSpec`): the configuration (observer, prefix range, step
    cap, online-update settings, DEAM warm-up) and the grid (``invocation``: suite, problems, methods,
    seeds, episodes).  A folder holds one configuration; ``--extend`` may add problems, methods, seeds
    or episodes.  ``python -m dpp experiment --spec DIR/experiment.json`` reruns (resumes) it.
``runs/<problem>/<method>-seed<S>.jsonl``
    One RDPP record file per run (``/`` in a problem name becomes ``_``; a method name's settings
    ``demp:M=4`` are written ``demp_M=4``, :func:`~dpp.game.registry.method_file_name`).  Its header
    holds, besides the protocol's fields, ``experiment`` (the run's identity: problem, method, seed,
    configuration), ``observer_hash`` (the pretrained observer's cache key: a key of its configuration),
    ``observer_weights_sha256`` (of its weights before the first episode: which observer, by content;
    docs/reproducibility.md), ``observer_check`` (the summary of its rational-observer check, below),
    ``environment`` (versions, CPU capability, threads) and the ``host`` and ``pid`` of the process that
    started it.
``observers/<hash>.pt``, ``observers/<hash>.check.json``
    The pretrained observers and their full check reports (the default cache folder is ``DIR`` itself;
    see ``cache_dir``).
``index.json``
    Per run (``runs``): file, status, the host and process id that last ran it, wall and CPU time of its
    task (seconds), the episodes found before it started (a resumed run), its ``observer_weights_sha256``
    and its metrics; per observer pretrained here (``observers``): problem, seed, weights hash, host,
    process id, wall and CPU time.  A cache and a
    log: whether a run is finished is always decided from its record file.
``summary.json``, ``summary.csv``, ``runs.csv``, ``initial_condition.csv``
    The summary (:func:`summarize_experiment`): per method, suite-level means with 95 % percentile
    bootstrap intervals over runs (problems × seeds); per-run metrics (``runs.csv`` with each run's
    ``observer_hash`` and ``observer_weights_sha256``); the initial condition; ``observer_weights``
    (:func:`observer_weights`: the weights behind every run, and the (problem, seed) whose methods
    faced different ones).

The observer behind each run is checked
---------------------------------------
A learned observer is pretrained once per (problem, seed) and checked there against AM's cost-based
observer (:func:`observers.cache.checked_observer`: the rational-observer check of the paper's
Assumption 1, :func:`observers.rational.rational_check`; the report is cached beside the observer).
Every run records the check's summary (:func:`observers.cache.check_summary`: ``passed``, the
figures and their verdicts) in its header as ``observer_check``; ``runs.csv`` has
``observer_check_passed`` and the figures per run, and ``summary.json`` has ``observer_checks``: how
many observers were checked and failed, and which runs they are behind.  A run whose observer fails
the check is still run, and flagged (``observer_check_passed`` false); the command line warns.  A
cost-based observer is not checked (it is the kind of observer the check measures against):
``observer_checks`` says so and ``observer_check_passed`` is empty.

Crash safety and resumption
---------------------------
Every episode line is fsync-ed by the protocol; ``index.json``, ``experiment.json`` and the summaries
are written to a temporary file and renamed.  Rerunning the same command skips every run whose file has
a matching header and at least ``K`` episodes, and resumes a torn one by deterministic replay (the
protocol checks the replay against the file).  A file whose header names another run is never
overwritten: the runner stops and says so.

Executors
---------
``workers = W >= 1``: a local pool of ``W`` processes (``forkserver`` start method where available,
else ``spawn``: forking a process that has loaded torch can deadlock).  ``workers = 0``: in this
process, one run after another.  ``scheduler = "tcp://host:port"`` (or a ``dask.distributed.Client``):
a Dask cluster; its workers must import this package and see ``DIR`` at the same path (a shared file
system).  Every task that uses torch sets it to one thread.

Metrics
-------
Per run (:func:`run_metrics`), over its first ``K`` records: the mean ``P(G* | ζ)`` over the paper's
episode windows 1–50, 151–200, 351–400 (those the run covers completely) and over all episodes, the
same for ``P(G*)`` on the length-matched prefix ``⌊α · T_honest⌋`` (``p_true_matched``), the mean cost
ratio and steps after the last deceptive point, the fraction of truncated episodes, and the initial
condition: episode 0's ``P(G*)`` averaged exactly over ``α ~ U[lo, hi]`` from its belief along the path
(before any update), on the own-length and on the length-matched prefix.

Modules
-------
:mod:`~dpp.game.experiment.config`
    :class:`ExperimentConfig`, :class:`RunSpec` (run ids and run files), the run header's identity.
:mod:`~dpp.game.experiment.spec`
    :class:`ExperimentSpec` (its JSON form is ``experiment.json``), :func:`plan_runs`.
:mod:`~dpp.game.experiment.store`
    The output folder (:class:`~dpp.game.experiment.store.RunStore`: ``experiment.json``, run files
    classified by what they hold, ``index.json``), the lock per run file, :func:`read_experiment`.
:mod:`~dpp.game.experiment.tasks`
    What a worker runs: an observer's pretraining and check, one RDPP run.
:mod:`~dpp.game.experiment.executors`
    Inline, a local process pool, a Dask cluster, and the one wait loop
    (:func:`~dpp.game.experiment.executors.drain`) the runner and the pirate studies share.
:mod:`~dpp.game.experiment.summary`
    :func:`run_metrics`, :func:`summarize_experiment`, and one run's report (:func:`summarize`).
:mod:`~dpp.game.experiment.tables`
    The CSV files beside the summary and the text tables the command line prints.
:mod:`~dpp.game.experiment.runner`
    :func:`run_experiment`.
:mod:`~dpp.game.experiment.pirate_studies`
    :func:`run_pirate_experiment`.
"""

from ..observers import LEARNED_OBSERVERS
from .config import EXPERIMENT_FORMAT, ExperimentConfig, ExperimentError, RunSpec, run_file
from .pirate_studies import PIRATE_FORMAT, run_pirate_experiment
from .runner import ExperimentResult, run_experiment
from .spec import ExperimentSpec, plan_runs
from .store import read_experiment
from .summary import METRICS, SUMMARY_FORMAT, observer_checks, observer_weights, run_metrics, summarize_experiment
from .tables import CHECK_COLUMNS, format_initial_condition, format_method_table, format_tables

__all__ = [
    "ExperimentSpec",
    "ExperimentConfig",
    "ExperimentError",
    "ExperimentResult",
    "RunSpec",
    "LEARNED_OBSERVERS",
    "run_experiment",
    "plan_runs",
    "run_metrics",
    "summarize_experiment",
    "run_file",
    "read_experiment",
    "observer_checks",
    "observer_weights",
    "run_pirate_experiment",
    "METRICS",
    "CHECK_COLUMNS",
    "format_tables",
    "format_method_table",
    "format_initial_condition",
    "EXPERIMENT_FORMAT",
    "SUMMARY_FORMAT",
    "PIRATE_FORMAT",
]

