"""The files of saved learned observers (:meth:`observers.lstm.LSTMObserver.save` / ``load``): their
format tag and version, the fingerprint of the map an observer was trained on, and the checks a file
passes before it is loaded (a torch archive of weights and plain containers only, this format and
version, trained on this map, domain and goal set).
"""

from __future__ import annotations

import pickle
import zipfile
from pathlib import Path

import torch

from dpp.domain import domain_of
from dpp.errors import ObserverFileError
from dpp.problem import Problem

__all__ = ["FILE_FORMAT", "FILE_VERSION", "map_fingerprint", "read_observer_file", "check_trained_for",
           "check_family", "problem_record", "fitted_observer_payload", "load_fitted_observer"]

#: ``format`` tag and version of saved observer files.
FILE_FORMAT = "dpp.lstm-observer"
FILE_VERSION = 1


def map_fingerprint(problem: Problem) -> str:
    """SHA-256 of the map's content (:meth:`dpp.domain.Domain.map_sha256`: a grid's terrain and shape, a
    graph's edges, weights and coordinates): identifies the map an observer was trained on."""
    return domain_of(problem).map_sha256(problem)


def _size(rec: dict) -> str:
    """A recorded map's size in words: ``"49 x 49"`` (grid, plane) or ``"300 nodes, 1100 edges"`` (graph)."""
    if "width" in rec and "height" in rec:
        return f"{rec['width']} x {rec['height']}"
    return ", ".join(f"{rec[k]} {k}" for k in ("nodes", "edges") if k in rec) or "size not recorded"


def read_observer_file(path: Path) -> dict:
    """The payload of the observer file ``path``, checked to be this format and version.

    Raises
    ------
    ObserverFileError
        Missing or unreadable file, not a torch archive, objects other than weights and plain
        containers, or another format or version; the message says which.
    """
    if not path.is_file():
        raise ObserverFileError(f"observer file {str(path)!r} not found; train one with 'python -m dpp observer train'")
    if not zipfile.is_zipfile(path):
        raise ObserverFileError(f"{path}: not an observer file (not a torch archive; corrupt or another kind of file)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        raise ObserverFileError(
            f"{path}: not an observer file (it holds objects other than weights and plain containers)"
        ) from None
    except Exception as exc:  # torch raises many types for truncated or damaged archives
        raise ObserverFileError(f"{path}: corrupt observer file ({type(exc).__name__}); retrain or re-copy it") from None
    if not isinstance(payload, dict) or payload.get("format") != FILE_FORMAT:
        raise ObserverFileError(f"{path}: not a {FILE_FORMAT} file (saved by something else)")
    if payload.get("version") != FILE_VERSION:
        raise ObserverFileError(
            f"{path}: observer file version {payload.get('version')!r}, this code reads version {FILE_VERSION}; retrain it"
        )
    return payload


def check_trained_for(path: Path, rec: dict, problem: Problem) -> None:
    """Refuse an observer file whose problem record ``rec`` is not ``problem``'s map, domain and goals.

    Raises
    ------
    ObserverFileError
        Another map (its terrain is fingerprinted, so a map of the same size with other obstacles is
        refused), another domain, or another goal set; the message says which.
    KeyError
        ``rec`` lacks an entry (the caller reports the file as incomplete).
    """
    if rec["map_sha256"] != map_fingerprint(problem):
        here = domain_of(problem).map_summary(problem)
        name, size = here["map_name"], _size(here)
        if _size(rec) == size:
            what = "terrain differs" if "width" in here else "edges, weights or coordinates differ"
            which = f"another {size} map ({rec['map_name']!r}; the {what} from {name!r})"
        else:
            which = f"map {rec['map_name']!r} ({_size(rec)}), not on {name!r} ({size})"
        raise ObserverFileError(f"{path}: observer was trained on {which}; train one for this map")
    domain = domain_of(problem)
    trained = rec.get("kind", "grid")  # files from before the continuous domain carry no kind
    if trained != domain.name:
        raise ObserverFileError(
            f"{path}: observer was trained on a {trained} problem of this map; train one for this problem type"
        )
    goals = [domain.plain_position(g) for g in problem.goals]
    if [domain.plain_position(g) for g in rec["goals"]] != goals:
        raise ObserverFileError(
            f"{path}: observer was trained for goals {rec['goals']}, the problem has goals {goals}; "
            f"give the same candidate goals in the same order"
        )


def problem_record(observer) -> dict:
    """The problem record of an observer file: what ``check_trained_for`` compares (reads only the
    observer's ``problem`` and ``_domain``)."""
    d, p = observer._domain, observer.problem
    return {
        **d.map_summary(p),  # map_name, width, height (grid, plane); map_name, nodes, edges (graph)
        "map_sha256": map_fingerprint(p),
        "goals": [d.plain_position(g) for g in p.goals],
        "start": d.plain_position(p.start),
        **d.kind_entry(),
        **d.parameters(p),
        "name": p.name,
    }


def check_family(path, payload: dict, families) -> None:
    """Refuse an observer file of another family than ``families`` (a file without one is an LSTM's).

    Raises
    ------
    ObserverFileError
        The message names the file's family and how to load it.
    """
    family = payload.get("family", "lstm")
    if family not in families:
        raise ObserverFileError(
            f"{path}: holds a {family!r} observer, not one of {', '.join(families)}; load it with "
            f"observers.families.load_observer (or give the file as --observer FILE)"
        )


def fitted_observer_payload(observer, **content) -> dict:
    """The observer-file payload of a non-network learned observer (memory, bayes): the format header, its
    family, configuration, problem record, update counts and info, then ``content`` (its own tensors)."""
    from dpp.fileio import to_plain

    return {
        "format": FILE_FORMAT,
        "version": FILE_VERSION,
        "family": observer.family,
        "config": observer.config.to_dict(),
        # the one record of an observer file (it reads only .problem and ._domain, which these have too)
        "problem": problem_record(observer),
        **content,
        "n_pretraining": int(observer._n_pretraining),
        "n_updates": int(observer.n_updates),
        "info": to_plain(observer.info),
    }


def load_fitted_observer(cls, config_cls, path, problem: Problem, restore, what: str):
    """Load a file written from :func:`fitted_observer_payload`: read and check it (family, map and goals),
    build ``cls(problem, config_cls.from_dict(...))``, let ``restore(observer, payload)`` put back its own
    content, then the update counts and info.  Any missing or malformed entry is an
    :class:`~dpp.errors.ObserverFileError` naming ``what`` (e.g. ``"memory observer"``)."""
    from dpp.errors import DPPError

    path = Path(path)
    payload = read_observer_file(path)
    try:
        check_family(path, payload, cls.FAMILIES)
        check_trained_for(path, payload["problem"], problem)
        obs = cls(problem, config_cls.from_dict(payload["config"]))
        restore(obs, payload)
        obs._n_pretraining = int(payload["n_pretraining"])
        obs.n_updates = int(payload["n_updates"])
        obs.info = dict(payload.get("info", {}))
    except ObserverFileError:
        raise
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, DPPError) as exc:
        raise ObserverFileError(f"{path}: {what} file is incomplete or corrupt ({type(exc).__name__}: {exc})"[:300]) from None
    return obs
