"""Bundles of pretrained observers: rerun an experiment against the very weights of another folder.

An experiment's pretrained observers (``OUT/observers/<key>.pt``, small LSTMs) depend on the machine
that pretrained them (docs/reproducibility.md), so rerunning a committed run on another machine needs
*those* files, not the command that made them.  A bundle carries them with a manifest of their content
hashes:

* :func:`write_bundle` packs an experiment folder's observers into one ``.tar.xz`` (or ``.tar``) whose
  ``manifest.json`` lists, per observer, its cache key, problem, seed, the SHA-256 of its weights
  (``observer_weights_sha256``, as run headers state it) and of its file.  Each weight hash is checked
  against the one the folder's runs recorded before it is written (a file replaced after its runs is
  refused).  The archive is deterministic: the same observers give the same bytes (no dates, owners or
  absolute paths in it).
* :func:`verify_bundle` unpacks one (or reads a folder holding ``manifest.json``) and checks every file
  and every weight hash: ``python -m dpp observer verify BUNDLE``.
* :func:`observers_from` is what ``python -m dpp experiment --observers-from SOURCE`` uses: ``SOURCE`` is
  a bundle, a folder with a manifest, an experiment folder (its runs' recorded weight hashes are then
  the manifest) or a plain folder of ``<key>.pt`` files (nothing to check against).  The observers the
  experiment needs are loaded and their weights checked *before* they are copied into the cache, so a
  mismatch leaves the cache as it was; the message names the observer and both hashes.

Examples
--------
>>> sorted(manifest_entry_keys())
['check', 'file', 'file_sha256', 'key', 'observer_weights_sha256', 'problem', 'seed']
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import tarfile
import tempfile
from pathlib import Path
from typing import Iterable

from dpp.builtin_problems import builtin_problem
from dpp.errors import ObserverFileError
from dpp.fileio import json_text, write_atomic
from dpp.problem import Problem

__all__ = ["BUNDLE_FORMAT", "MANIFEST", "manifest_entry_keys", "bundle_manifest", "write_bundle", "unpack_bundle",
           "verify_bundle", "observers_from"]

#: Format tag of a bundle's ``manifest.json``.
BUNDLE_FORMAT = "dpp-observer-bundle/1"
#: The manifest's name inside a bundle (and in a folder that is one, unpacked).
MANIFEST = "manifest.json"
#: The members a bundle may hold: the manifest, observer files and their check reports by cache key.  Any
#: other name (an absolute path, ``..``, a link) is refused on unpacking.
_MEMBER = re.compile(r"^(manifest\.json|observers/[0-9a-f]{24}\.(pt|check\.json))$")
_ENTRY_KEYS = ("key", "problem", "seed", "observer_weights_sha256", "file", "file_sha256", "check")


def manifest_entry_keys() -> tuple[str, ...]:
    """The keys of one observer's entry in a manifest (``observers`` list of :func:`bundle_manifest`)."""
    return _ENTRY_KEYS


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _weights_of(path: Path, problem: Problem) -> str:
    from observers.families import load_observer

    return load_observer(path, problem).weights_sha256()  # any family; refuses a file of another map or goal set


def _recorded_observers(folder: Path) -> tuple[str, dict[str, dict]]:
    """The observer kind (``lstm``, ``lstm-quick``) of an experiment folder and ``key -> {"problem",
    "seed", "observer_weights_sha256"}`` of the observers its runs faced or it pretrained (the weight hash
    None where the folder predates recording it)."""
    try:
        experiment = json.loads((folder / "experiment.json").read_text())
        index = json.loads((folder / "index.json").read_text())
    except (OSError, ValueError):
        raise ObserverFileError(f"{folder} is not an experiment folder (no readable experiment.json and index.json); "
                                f"give the --out folder of 'python -m dpp experiment'") from None
    kind = experiment.get("config", {}).get("observer")
    from .observers import LEARNED_OBSERVERS

    if kind not in LEARNED_OBSERVERS:
        raise ObserverFileError(f"{folder}: its observer {kind!r} is not a learned one; nothing to bundle")
    out: dict[str, dict] = {}
    # the runs say which weights they faced; the pretrainings which problem and seed made them
    sources = [(k, v.get("problem"), v.get("seed"), v) for k, v in (index.get("observers") or {}).items()]
    for run_id, run in (index.get("runs") or {}).items():
        problem, _, seed = run_id.split("|")
        if run.get("observer_hash"):
            sources.append((run["observer_hash"], problem, int(seed), run))
    for key, problem, seed, entry in sources:
        weights = entry.get("observer_weights_sha256")
        known = out.setdefault(key, {"problem": problem, "seed": int(seed), "observer_weights_sha256": weights})
        if weights and known["observer_weights_sha256"] and weights != known["observer_weights_sha256"]:
            raise ObserverFileError(f"{folder}: the runs of {problem} seed {seed} faced two sets of weights under one "
                                    f"observer key {key} ({known['observer_weights_sha256'][:12]}…, {weights[:12]}…): "
                                    f"its folder mixes observers pretrained on two machines; bundle one of them")
        known["observer_weights_sha256"] = known["observer_weights_sha256"] or weights
    return kind, out


def bundle_manifest(folder: str | os.PathLike) -> dict:
    """The manifest of the observers in experiment folder ``folder``, each file loaded and checked.

    Returns
    -------
    dict
        ``format`` (:data:`BUNDLE_FORMAT`), ``observer`` (``lstm`` or ``lstm-quick``), ``dpp`` (the
        package version), ``environment`` (this machine's block, :func:`dpp.environment.environment`:
        where the bundle was made, not necessarily where the observers were pretrained) and
        ``observers``: one entry per observer (:func:`manifest_entry_keys`) in key order, ``file`` and
        ``check`` (None when there is no check report) relative to the bundle.

    Raises
    ------
    ObserverFileError
        ``folder`` is no experiment folder of a learned observer, lacks a run's observer file, or holds
        one whose weights are not those its runs recorded (the message names it and both hashes).
    """
    from dpp import __version__
    from dpp.environment import environment

    folder = Path(folder)
    kind, recorded = _recorded_observers(folder)
    if not recorded:
        raise ObserverFileError(f"{folder} records no pretrained observer (no run against a learned one yet)")
    entries = []
    for key in sorted(recorded):
        rec = recorded[key]
        path = folder / "observers" / f"{key}.pt"
        if not path.is_file():
            raise ObserverFileError(f"{folder} has no observer file observers/{key}.pt ({rec['problem']} seed "
                                    f"{rec['seed']}), which its runs used; bundle the folder they ran in")
        weights = _weights_of(path, builtin_problem(rec["problem"]))
        if rec["observer_weights_sha256"] and weights != rec["observer_weights_sha256"]:
            raise ObserverFileError(_mismatch(f"{folder}/observers/{key}.pt", rec, rec["observer_weights_sha256"],
                                              weights, "its runs recorded"))
        check = path.with_name(f"{key}.check.json")
        entries.append({"key": key, "problem": rec["problem"], "seed": rec["seed"], "observer_weights_sha256": weights,
                        "file": f"observers/{key}.pt", "file_sha256": _sha256_file(path),
                        "check": f"observers/{check.name}" if check.is_file() else None})
    return {"format": BUNDLE_FORMAT, "observer": kind, "dpp": __version__, "environment": environment(load_torch=True),
            "observers": entries}


def _mismatch(where: str, rec: dict, expected: str, got: str, said: str) -> str:
    return (f"{where} ({rec['problem']} seed {rec['seed']}) holds weights {got} but {said} {expected}: "
            f"not the observer the runs faced (replaced or corrupted); use the bundle or folder they came from")


def _add(tar: tarfile.TarFile, name: str, data: bytes) -> None:
    info = tarfile.TarInfo(name)
    info.size, info.mtime, info.mode = len(data), 0, 0o644  # no date, owner or path: the same bytes every time
    tar.addfile(info, io.BytesIO(data))


def write_bundle(folder: str | os.PathLike, out: str | os.PathLike) -> dict:
    """Pack the observers of experiment folder ``folder`` (:func:`bundle_manifest`) into ``out``.

    Parameters
    ----------
    folder : path
        An experiment's output folder (``python -m dpp experiment --out``).
    out : path
        The archive: ``.tar.xz`` (xz-compressed) or ``.tar``; its folder must exist.  Written to a temporary
        file and renamed.

    Returns
    -------
    dict
        The manifest written (``manifest.json``, first member of the archive).
    """
    out = Path(out)
    mode = "w:xz" if out.name.endswith((".tar.xz", ".txz")) else "w" if out.name.endswith(".tar") else None
    if mode is None:
        raise ObserverFileError(f"{out}: a bundle is a .tar.xz (or .tar) file; name it so")
    manifest = bundle_manifest(folder)
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode=mode, format=tarfile.USTAR_FORMAT) as tar:
        _add(tar, MANIFEST, json_text(manifest).encode())
        for entry in manifest["observers"]:
            for member in (entry["file"], entry["check"]):
                if member is not None:
                    _add(tar, member, (Path(folder) / member).read_bytes())
    write_atomic(out, buf.getvalue())
    return manifest


def unpack_bundle(path: str | os.PathLike, dest: str | os.PathLike) -> dict:
    """Unpack bundle ``path`` into folder ``dest`` (``dest/manifest.json``, ``dest/observers/``) and return
    its manifest; members other than those a bundle holds are refused, nothing is written outside
    ``dest``.  The files are not checked here (:func:`verify_bundle`)."""
    path, dest = Path(path), Path(dest)
    try:
        tar = tarfile.open(path, mode="r:*")
    except (OSError, tarfile.TarError) as exc:
        raise ObserverFileError(f"{path}: not a readable observer bundle ({exc}); give a .tar.xz written by "
                                f"'python -m dpp observer bundle' or a folder") from None
    with tar:
        for member in tar.getmembers():
            if not (member.isfile() and _MEMBER.match(member.name)):
                raise ObserverFileError(f"{path}: member {member.name!r} is not part of an observer bundle (only "
                                        f"{MANIFEST} and observers/<key>.pt, .check.json); refused, nothing unpacked "
                                        f"past it")
            target = dest / member.name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(tar.extractfile(member).read())
    return _read_manifest(dest, path)


def _read_manifest(folder: Path, origin: Path) -> dict:
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        raise ObserverFileError(f"{origin}: no readable {MANIFEST}; not an observer bundle") from None
    if not isinstance(manifest, dict) or manifest.get("format") != BUNDLE_FORMAT:
        raise ObserverFileError(f"{origin}: {MANIFEST} is of format {manifest.get('format') if isinstance(manifest, dict) else None!r}, "
                                f"not {BUNDLE_FORMAT!r} (written by another version?)")
    return manifest


def _check_entries(folder: Path, manifest: dict, keys: Iterable[str] | None, origin: Path) -> dict[str, str]:
    """Check the files (SHA-256 of their bytes) and weights of the manifest's entries ``keys`` (all when
    None) in ``folder``; ``key -> observer_weights_sha256``."""
    entries = {e["key"]: e for e in manifest.get("observers", [])}
    out = {}
    for key in sorted(entries if keys is None else keys):
        entry = entries[key]
        path = folder / entry["file"]
        if not path.is_file():
            raise ObserverFileError(f"{origin} lacks {entry['file']} ({entry['problem']} seed {entry['seed']}), "
                                    f"which its manifest lists")
        if entry.get("file_sha256") and _sha256_file(path) != entry["file_sha256"]:
            raise ObserverFileError(f"{origin}: {entry['file']} ({entry['problem']} seed {entry['seed']}) is not the "
                                    f"file its manifest lists (SHA-256 {entry['file_sha256'][:12]}…): replaced or "
                                    f"corrupted; use the bundle as written")
        weights = _weights_of(path, builtin_problem(entry["problem"]))
        if weights != entry["observer_weights_sha256"]:
            raise ObserverFileError(_mismatch(f"{origin}: {entry['file']}", entry, entry["observer_weights_sha256"],
                                              weights, "its manifest says"))
        out[key] = weights
    return out


def verify_bundle(source: str | os.PathLike) -> dict:
    """Check every observer of a bundle (an archive, or a folder holding ``manifest.json``).

    Returns
    -------
    dict
        The manifest, every file and weight hash in it confirmed.

    Raises
    ------
    ObserverFileError
        Not a bundle, a member that a bundle does not hold, a missing file, or a file or weights other
        than the manifest says (the message names the observer and the hashes).
    """
    source = Path(source)
    if source.is_dir():
        manifest = _read_manifest(source, source)
        _check_entries(source, manifest, None, source)
        return manifest
    with tempfile.TemporaryDirectory(prefix="dpp-bundle-") as tmp:
        manifest = unpack_bundle(source, tmp)
        _check_entries(Path(tmp), manifest, None, source)
    return manifest


def observers_from(source: str | os.PathLike, wanted: list[tuple[Problem, int]], *, quick: bool = False,
                   cache_dir: str | os.PathLike | None = None, family: str = "lstm") -> dict[str, str]:
    """Copy the observers of ``wanted`` from ``source`` into the cache, their weights checked first
    (module docstring); what ``--observers-from`` does.

    Parameters
    ----------
    source : path
        A bundle (``.tar.xz``, ``.tar``), a folder holding ``manifest.json``, an experiment folder (checked
        against the weight hashes its runs recorded, where they did) or a folder of ``<key>.pt`` /
        ``observers/<key>.pt`` files (not checked: it says nothing to check against).
    wanted : list of (Problem, int)
        The (problem, seed) whose observer the experiment needs.
    quick : bool
        The small configuration (``lstm-quick``); a bundle of the other kind is refused.
    family : str
        The observer family (:data:`observers.families.FAMILIES`); a bundle of another family is refused.
    cache_dir : path, optional
        The cache to copy into (:func:`observers.cache.import_observers`).

    Returns
    -------
    dict
        ``key -> observer_weights_sha256`` of every observer imported.

    Raises
    ------
    ObserverFileError
        ``source`` lacks an observer of ``wanted``, is of the other observer kind, or holds a file whose
        weights are not those its manifest (or its runs) state: refused before the cache is touched.
    """
    from observers.cache import import_observers, observer_cache_key, observer_configs

    source = Path(source)
    keys = [observer_cache_key(p, *observer_configs(s, quick, family), s) for p, s in wanted]
    kind = family + ("-quick" if quick else "")
    if source.is_file():
        with tempfile.TemporaryDirectory(prefix="dpp-bundle-") as tmp:
            manifest = unpack_bundle(source, tmp)
            _checked(Path(tmp), manifest, keys, wanted, kind, source)
            return import_observers(tmp, wanted, quick=quick, cache_dir=cache_dir, family=family)
    if (source / MANIFEST).is_file():
        _checked(source, _read_manifest(source, source), keys, wanted, kind, source)
    elif (source / "experiment.json").is_file() and (source / "index.json").is_file():
        _, recorded = _recorded_observers(source)
        for key, (problem, seed) in zip(keys, wanted):
            rec = recorded.get(key)
            path = source / "observers" / f"{key}.pt"
            if rec and rec["observer_weights_sha256"] and path.is_file():
                weights = _weights_of(path, problem)
                if weights != rec["observer_weights_sha256"]:
                    raise ObserverFileError(_mismatch(str(path), rec, rec["observer_weights_sha256"], weights,
                                                      "the folder's runs recorded"))
    return import_observers(source, wanted, quick=quick, cache_dir=cache_dir, family=family)


def _checked(folder: Path, manifest: dict, keys: list[str], wanted: list[tuple[Problem, int]], kind: str,
             origin: Path) -> None:
    if manifest.get("observer") != kind:
        raise ObserverFileError(f"{origin} bundles {manifest.get('observer')!r} observers, the experiment needs "
                                f"{kind!r} ones; give the bundle of that observer")
    listed = {e["key"] for e in manifest.get("observers", [])}
    missing = [f"{p.name} seed {s} ({k}.pt)" for k, (p, s) in zip(keys, wanted) if k not in listed]
    if missing:
        raise ObserverFileError(f"{origin} has no pretrained observer for {', '.join(missing)}; pretrain them (drop "
                                f"--observers-from) or give the bundle that holds them")
    _check_entries(folder, manifest, dict.fromkeys(keys), origin)
