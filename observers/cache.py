"""Pretrained learned observers, cached on disk by a content hash.

Pretraining an LSTM observer takes seconds to a minute; every run of the same problem and seed with
the same configuration would otherwise train the very same network again (``rdpp`` resumed, the
methods of one experiment cell, a second run of the same command).  :func:`pretrained_observer`
trains once, saves the observer under ``cache_dir/observers/<hash>.pt`` (written to a temporary file
and renamed, so a crash never leaves a half-written entry), and loads it afterwards.  The loaded
observer is the trained one bit for bit: weights, optimiser state, rehearsal store and generator state.

The key (:func:`observer_cache_key`) is a key of the *configuration*: it hashes what the pretraining is
given (the map's terrain, the start, the candidate goals (not which one is true: pretraining uses every
goal alike), the diagonal cost, the seed, the three configurations (architecture, data, optimisation),
the observer file version and the package version), not the weights that come out.  The same key gives
the same weights on one machine with one set of versions, and other weights on another CPU or torch
(torch picks its kernels by the CPU: docs/reproducibility.md).  Runs record it in their header
(``observer_hash``) beside the hash of the weights themselves (``observer_weights_sha256``:
:meth:`observers.lstm.LSTMObserver.weights_sha256`), and a paired comparison pairs by the latter.

:func:`checked_observer` adds the rational-observer check (:func:`observers.rational.rational_check`
against AM's observer): its report is cached beside the observer as ``<hash>.check.json`` (same key),
so a run can record it in its header without checking again.

:func:`import_observers` copies given observer files (another folder's cache, an archive unpacked) into
a cache, so that runs face those very weights instead of pretraining (``python -m dpp experiment
--observers-from DIR``).

Every function takes the observer's ``family`` (:data:`observers.families.FAMILIES`: ``lstm``, the
default, ``gru``, ``transformer``, ``memory``): each family is pretrained by its own recipe
(:func:`observer_configs`) from the same pretraining data generator, and its key names the family
(an LSTM's key is the one from before the families existed).

Cache folder: ``cache_dir`` if given, else ``$DPP_CACHE_DIR``, else ``$XDG_CACHE_HOME/dpp``, else
``~/.cache/dpp``.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np

from dpp.domain import domain_of
from dpp.errors import ObserverFileError
from dpp.fileio import to_plain, write_atomic
from dpp.problem import Problem

from .families import check_family_name, load_observer, pretrain_family
from .lstm import LSTMObserver, LSTMObserverConfig
from .lstm_files import FILE_VERSION, map_fingerprint
from .pretrain import DataConfig, TrainConfig

__all__ = ["CHECK_VERSION", "CHECK_SUMMARY_KEYS", "default_cache_dir", "observer_configs", "observer_cache_key",
           "pretrained_observer", "checked_observer", "cached_check", "check_summary", "import_observers"]

#: Version of the cached check reports: bump it when the check's figures or suite change meaning, so
#: that reports cached by older code are computed again.
CHECK_VERSION = 3
#: The entries of a check report that :func:`check_summary` keeps (what a run header records).
CHECK_SUMMARY_KEYS = ("passed", "checks", "argmax_agreement", "argmax_agreement_by_kind", "true_goal_rank_agreement",
                      "entropy_spearman", "entropy_kendall", "tv_distance", "ece", "beta", "reference_outperformed",
                      "closeness", "unfitted", "log_loss", "cost_observer", "n_trajectories", "n_prefixes",
                      "observer_hash", "observer_weights_sha256", "check_version", "check_seed", "thresholds")


def default_cache_dir() -> Path:
    """``$DPP_CACHE_DIR``, else ``$XDG_CACHE_HOME/dpp``, else ``~/.cache/dpp``."""
    env = os.environ.get("DPP_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "dpp"


def observer_configs(seed: int, quick: bool = False, family: str = "lstm") -> tuple[object, DataConfig, TrainConfig | None]:
    """The architecture, data and optimisation settings of the observer of ``family`` pretrained for ``seed``.

    One ``SeedSequence(seed, spawn_key=(2,))`` is spawned into the seeds of the initial weights, the
    data and the batch order, whatever the family: the families of one seed are pretrained on the very
    same walks.  ``quick`` gives a small network and data set (seconds), for tests and smoke runs.

    The recipes: ``lstm`` (:class:`~observers.lstm.LSTMObserverConfig`, hidden 64, 2 layers), ``gru``
    (the same class with ``cell="gru"``, one layer of 96) and ``transformer`` (:class:`~observers.transformer.TransformerObserverConfig`, d_model 32, 2
    layers, 2 heads) are trained alike (:class:`~observers.pretrain.TrainConfig`); ``memory``
    (:class:`~observers.memory.MemoryObserverConfig`) remembers the training walks and fits its
    parameters on the held-out ones (:func:`observers.memory.pretrain_memory`), ``bayes``
    (:class:`~observers.bayes.BayesObserverConfig`) fits its rationality and goal prior on the training
    walks (:func:`observers.bayes.pretrain_bayes`): neither has a ``TrainConfig`` (None).
    """
    check_family_name(family)
    a, b, c = (int(s.generate_state(1, np.uint32)[0]) for s in np.random.SeedSequence(int(seed), spawn_key=(2,)).spawn(3))
    data = DataConfig(n_honest=6, n_noisy=6, n_varied=8, seed=b) if quick else DataConfig(seed=b)
    train = TrainConfig(epochs=6, lr_schedule="constant", seed=c) if quick else TrainConfig(seed=c)  # quick: no time to decay
    if family == "memory":
        from .memory import MemoryObserverConfig

        return MemoryObserverConfig(seed=a), data, None
    if family == "bayes":
        from .bayes import BayesObserverConfig

        return BayesObserverConfig(seed=a), data, None
    if family == "transformer":
        from .transformer import TransformerObserverConfig

        arch = TransformerObserverConfig(d_model=16, heads=2, ff=32, head_hidden=16, seed=a) if quick else \
            TransformerObserverConfig(seed=a)
        return arch, data, train
    if family == "gru":
        # one layer of 96: two GRU layers took ~2x the LSTM's CPU time per epoch at widths 48 and 64, one
        # layer of 96 1.3-1.7x (docs/observers.md), so its pretraining stays within twice the LSTM's
        arch = LSTMObserverConfig(hidden=16, head_hidden=16, layers=1, seed=a, cell="gru") if quick else \
            LSTMObserverConfig(hidden=96, layers=1, seed=a, cell="gru")
        return arch, data, train
    arch = LSTMObserverConfig(hidden=16, head_hidden=16, seed=a) if quick else LSTMObserverConfig(seed=a)
    return arch, data, train


def _family_of_config(oc) -> str:
    from .bayes import BayesObserverConfig
    from .memory import MemoryObserverConfig
    from .transformer import TransformerObserverConfig

    if isinstance(oc, MemoryObserverConfig):
        return "memory"
    if isinstance(oc, BayesObserverConfig):
        return "bayes"
    if isinstance(oc, TransformerObserverConfig):
        return "transformer"
    return oc.cell


def _config_dict(cfg) -> dict:
    d = cfg.to_dict() if callable(getattr(cfg, "to_dict", None)) else dict(vars(cfg))
    d.pop("threads", None)  # thread count does not change the result
    return json.loads(json.dumps(d, default=list))


def _data_config_dict(problem: Problem, dc: DataConfig) -> dict:
    d = _config_dict(dc)
    for name in domain_of(problem).pretrain_ignored:
        d.pop(name, None)  # no effect in this domain (honest_spread on a grid): its observers keep their keys
    return d


def observer_cache_key(problem: Problem, oc, dc: DataConfig, tc: TrainConfig | None, seed: int) -> str:
    """The cache key of a pretrained observer: a SHA-256 (hex, 24 characters) of its *configuration*.

    It hashes what pretraining is given (the family (from ``oc``'s class), map, start, goals, domain
    parameters, seed, the three configurations (the memory observer's fitting grid in place of the
    optimisation's), the file and package versions), not the weights: equal keys mean "pretrained from
    the same inputs", which gives equal weights only on one machine with one set of versions.  Which
    weights a run faced is :meth:`observers.lstm.LSTMObserver.weights_sha256` (run headers:
    ``observer_weights_sha256``).  The thread count is left out (it does not change the result on one
    machine).

    Returns
    -------
    str
        The key, also the file name of the cached observer (``<key>.pt``) and its check (``<key>.check.json``).
    """
    from dpp import __version__

    family = _family_of_config(oc)
    extra: dict = {}
    if family != "lstm":  # an LSTM's record (and key) is the one from before the families
        extra["family"] = family
    if family == "memory":
        from .memory import FIT_GRID

        extra["fit_grid"] = {k: list(v) for k, v in FIT_GRID.items()}
    record = {
        "kind": "lstm-observer" if family == "lstm" else f"{family}-observer",
        **extra,
        "file_version": FILE_VERSION,
        "dpp": __version__,
        "map": map_fingerprint(problem),
        "start": domain_of(problem).plain_position(problem.start),
        "goals": [domain_of(problem).plain_position(g) for g in problem.goals],
        **domain_of(problem).kind_entry(),
        **domain_of(problem).parameters(problem),
        "seed": int(seed),
        "observer": _config_dict(oc),
        "data": _data_config_dict(problem, dc),
        "train": None if tc is None else _config_dict(tc),
    }
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:24]


def pretrained_observer(
    problem: Problem,
    seed: int = 0,
    *,
    quick: bool = False,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    log: Callable[[str], None] | None = None,
    progress: bool = False,
    progress_desc: str = "pretraining observer",
    family: str = "lstm",
) -> tuple[LSTMObserver, str]:
    """A learned observer pretrained on non-deceptive paths of ``problem``'s map, from the cache if there.

    Parameters
    ----------
    problem : Problem
    seed : int
        Seeds the initial weights, the data and the batch order (:func:`observer_configs`).
    quick : bool
        The small configuration (tests, smoke runs).
    cache_dir : path, optional
        Cache folder (default :func:`default_cache_dir`); created if missing.
    use_cache : bool
        False trains afresh and neither reads nor writes the cache.
    log : callable, optional
        ``log(str)``: one line saying whether the observer was loaded or trained (and its accuracy).
    progress : bool
        A tqdm bar on stderr over the pretraining epochs.
    progress_desc : str
        The bar's label.
    family : str
        The observer family (:data:`observers.families.FAMILIES`; default the paper's LSTM).

    Returns
    -------
    (observer, str)
        The observer (an :class:`~observers.lstm.LSTMObserver` for ``lstm`` and ``gru``) and its cache
        key (recorded as ``observer_hash`` in run headers).

    Raises
    ------
    ObserverFileError
        The cache folder cannot be created or written (the message names it).
    """
    oc, dc, tc = observer_configs(seed, quick, family)
    key = observer_cache_key(problem, oc, dc, tc, seed)
    label = "LSTM" if family == "lstm" else family
    path = None
    if use_cache:
        folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        path = folder / "observers" / f"{key}.pt"
        if path.is_file():
            try:
                obs = load_observer(path, problem, family)
            except ObserverFileError as exc:  # a damaged entry is retrained, not trusted
                if log is not None:
                    log(f"ignoring a damaged cached observer ({exc}); pretraining again")
            else:
                if log is not None:
                    log(f"loaded the pretrained {label} observer {key} from {path.parent}")
                return obs, key
    t0 = time.perf_counter()
    bar = None
    callback = None
    if progress and tc is not None:
        import sys

        from tqdm import tqdm

        bar = tqdm(total=tc.epochs, file=sys.stderr, desc=progress_desc, unit="epoch", leave=False)

        def callback(info: dict) -> None:
            bar.update(1)
            bar.set_postfix(loss=f"{info.get('heldout_loss', float('nan')):.3f}", refresh=False)

    try:
        obs, report = pretrain_family(problem, oc, dc, tc, progress=callback)
    finally:
        if bar is not None:
            bar.close()
    if log is not None:
        acc = report.accuracy.get(0.5, {}).get("learned", float("nan"))
        where = problem.name or domain_of(problem).map_summary(problem)["map_name"]
        log(f"pretrained the {label} observer on {where} in {time.perf_counter() - t0:.0f} s "
            f"(held-out accuracy at 50% of the path {acc * 100:.0f}%)")
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            obs.save(path)
        except OSError as exc:
            raise ObserverFileError(
                f"cannot write the observer cache in {path.parent} ({exc.strerror}); pass another --cache-dir "
                f"or --no-cache"
            ) from None
    return obs, key


def checked_observer(
    problem: Problem,
    seed: int = 0,
    *,
    quick: bool = False,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    log: Callable[[str], None] | None = None,
    progress: bool = False,
    check_seed: int = 0,
    family: str = "lstm",
) -> tuple[LSTMObserver, str, dict]:
    """:func:`pretrained_observer` plus its rational-observer check, both cached under the same key.

    The check is :func:`observers.rational.rational_check` against AM's observer with the default
    thresholds and suite seed ``check_seed``.  Its report is saved as ``<key>.check.json`` beside the
    observer and reused while the key, :data:`CHECK_VERSION`, the thresholds and ``check_seed`` match;
    otherwise (or when the file is missing or unreadable, or was made of other weights than the
    observer's: ``observer_weights_sha256``) the check runs again and the file is rewritten.  The
    observer is not changed by the check.

    Parameters
    ----------
    problem, seed, quick, cache_dir, use_cache, log, progress, family
        As for :func:`pretrained_observer` (``use_cache=False`` neither reads nor writes either file).
    check_seed : int
        Seed of the check's random suite paths.

    Returns
    -------
    (LSTMObserver, str, dict)
        The observer, its cache key, and the check report
        (:meth:`observers.rational.RationalReport.to_dict`, strict JSON) with ``observer_hash``,
        ``observer_weights_sha256`` (the weights checked), ``check_version``, ``check_seed`` and
        ``check_seconds`` added.

    Raises
    ------
    ObserverFileError
        The cache folder cannot be created or written.

    Examples
    --------
    >>> from dpp.builtin_problems import builtin_problem
    >>> obs, key, report = checked_observer(builtin_problem("standard-49"), quick=True)  # doctest: +SKIP
    >>> report["passed"], report["observer_hash"] == key                                # doctest: +SKIP
    (True, True)
    """
    from .rational import rational_check

    obs, key = pretrained_observer(problem, seed, quick=quick, cache_dir=cache_dir, use_cache=use_cache, log=log,
                                   progress=progress, family=family)
    wanted = {**_wanted(key, check_seed), "observer_weights_sha256": obs.weights_sha256()}
    path = None
    if use_cache:
        path = _check_path(key, cache_dir)
        record = _read_check(path, wanted)
        if record is not None:
            record["problem"] = problem.name or record.get("problem")
            if log is not None:
                log(f"loaded the rational-observer check of {key} ({'passed' if record.get('passed') else 'FAILED'})")
            return obs, key, record
    t0 = time.perf_counter()
    report = rational_check(obs, problem, seed=int(check_seed))
    record = {**to_plain(report.to_dict(), nan_as_none=True, unknown=None), **wanted, "check_seconds": time.perf_counter() - t0}
    if log is not None:
        log(f"rational-observer check of {key}: {'passed' if report.passed else 'FAILED'} "
            f"(agreement {report.argmax_agreement:.2f}, entropy Spearman {report.entropy_spearman:.2f}, "
            f"TV {report.tv_distance:.2f}) in {record['check_seconds']:.0f} s")
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(path, json.dumps(record, indent=1, sort_keys=True))
        except OSError as exc:
            raise ObserverFileError(
                f"cannot write the check report in {path.parent} ({exc.strerror}); pass another --cache-dir "
                f"or --no-cache"
            ) from None
    return obs, key, record


def _wanted(key: str, check_seed: int) -> dict:
    """What a cached check report must match to be reused."""
    from .rational import RationalThresholds

    return {"observer_hash": key, "check_version": CHECK_VERSION, "check_seed": int(check_seed),
            "thresholds": to_plain(asdict(RationalThresholds()), nan_as_none=True, unknown=None)}


def _check_path(key: str, cache_dir) -> Path:
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return folder / "observers" / f"{key}.check.json"


def _read_check(path: Path, wanted: dict) -> dict | None:
    if not path.is_file():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if isinstance(record, dict) and all(record.get(k) == v for k, v in wanted.items()):
        return record
    return None


def cached_check(problem: Problem, seed: int = 0, *, quick: bool = False, cache_dir: str | os.PathLike | None = None,
                 check_seed: int = 0, family: str = "lstm") -> dict | None:
    """The cached check report that :func:`checked_observer` would reuse for these arguments, else None.

    Neither trains nor checks nor loads the observer: it tells whether :func:`checked_observer` will be
    quick (the observer file must exist as well; see :func:`observer_cache_key`).  A report written
    before reports named their weights (no ``observer_weights_sha256``) is not reused.
    """
    key = observer_cache_key(problem, *observer_configs(seed, quick, family), seed)
    record = _read_check(_check_path(key, cache_dir), _wanted(key, check_seed))
    return record if record is not None and record.get("observer_weights_sha256") else None


def check_summary(report: dict) -> dict:
    """The part of a check report (:func:`checked_observer`) that a run records: ``passed``, the
    figures and their per-figure verdicts (``checks``), the thresholds and the report's identity;
    without timings, so that it is the same every time the cached report is read."""
    return {k: report[k] for k in CHECK_SUMMARY_KEYS if k in report}


def import_observers(source: str | os.PathLike, wanted: list[tuple[Problem, int]], *, quick: bool = False,
                     cache_dir: str | os.PathLike | None = None, family: str = "lstm") -> dict[str, str]:
    """Copy the pretrained observers of ``wanted`` from ``source`` into the cache, so that
    :func:`pretrained_observer` loads them instead of pretraining.

    Parameters
    ----------
    source : path
        A folder holding observer files by cache key: ``source/observers/<key>.pt`` (an experiment folder or
        an observer cache) or ``source/<key>.pt``; a ``<key>.check.json`` beside one is copied too (and
        reused only if it checked these weights).
    wanted : list of (Problem, int)
        The (problem, seed) whose observer is needed.
    quick : bool
        The small configuration (``lstm-quick``).
    family : str
        The observer family (:data:`observers.families.FAMILIES`).
    cache_dir : path, optional
        The cache to copy into (default :func:`default_cache_dir`).  An entry already there with other
        weights is replaced (and its check, of the other weights, is then made again).

    Returns
    -------
    dict
        ``key -> observer_weights_sha256`` of every observer imported.

    Raises
    ------
    ObserverFileError
        ``source`` is not a folder, lacks the observer of a (problem, seed) (the message names them and
        their keys), or holds a file that is not an observer of that problem.
    """
    import shutil

    src = Path(source)
    if not src.is_dir():
        raise ObserverFileError(f"--observers-from {src}: not a folder (give a folder holding <key>.pt files or "
                                f"observers/<key>.pt)")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    found: dict[str, tuple[Path, Problem]] = {}
    missing = []
    for problem, seed in wanted:
        key = observer_cache_key(problem, *observer_configs(seed, quick, family), seed)
        path = next((c for c in (src / "observers" / f"{key}.pt", src / f"{key}.pt") if c.is_file()), None)
        if path is None:
            missing.append(f"{problem.name} seed {seed} ({key}.pt)")
        else:
            found[key] = (path, problem)
    if missing:
        raise ObserverFileError(f"{src} has no pretrained observer for {', '.join(missing)}; pretrain them (drop "
                                f"--observers-from) or give the folder that holds them")
    out: dict[str, str] = {}
    for key, (path, problem) in found.items():
        weights = load_observer(path, problem, family).weights_sha256()  # refuses another map, goals or family
        dst = folder / "observers" / f"{key}.pt"
        if dst.is_file() and dst.resolve() == path.resolve():
            out[key] = weights
            continue
        if not (dst.is_file() and dst.read_bytes() == path.read_bytes()):
            try:
                dst.parent.mkdir(parents=True, exist_ok=True)
                tmp = dst.with_name(dst.name + ".importing")
                shutil.copyfile(path, tmp)
                os.replace(tmp, dst)
            except OSError as exc:
                raise ObserverFileError(f"cannot write the observer cache in {dst.parent} ({exc.strerror})") from None
        check = path.with_name(f"{key}.check.json")
        dst_check = dst.with_name(check.name)
        if check.is_file() and not dst_check.is_file():  # its check, reused only if of these weights (_wanted)
            write_atomic(dst_check, check.read_text())
        out[key] = weights
    return out
