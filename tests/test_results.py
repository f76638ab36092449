"""``results/``: an index (``results/README.md``) that names every result folder and every archive, and
archives that unpack to what the index says they hold."""

import re
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
INDEX = (RESULTS / "README.md").read_text(encoding="utf-8")
#: Observer bundles (``python -m dpp observer bundle``): weights with a manifest, checked by their own verifier.
BUNDLES = sorted(RESULTS.rglob("observer-*.tar.xz"))
#: The per-run study archives.
ARCHIVES = sorted(set(RESULTS.rglob("*.tar.xz")) - set(BUNDLES))


def test_the_index_names_every_result_folder():
    folders = sorted(p.name for p in RESULTS.iterdir() if p.is_dir())
    assert folders and all(f"]({f}/README.md)" in INDEX for f in folders), folders


def test_every_archive_is_in_the_index():
    assert ARCHIVES
    table = INDEX.split("## The archives", 1)[1].split("\n## ", 1)[0]
    for archive in ARCHIVES:
        rel = archive.relative_to(RESULTS).as_posix()
        assert f"`{rel}`" in table and f"tar -xJf results/{rel}" in table, rel


@pytest.mark.parametrize("archive", ARCHIVES, ids=lambda p: p.relative_to(RESULTS).as_posix())
def test_an_archive_unpacks_to_plain_files_inside_its_folder(archive):
    with tarfile.open(archive, "r:xz") as tar:
        members = tar.getmembers()
    files = [m for m in members if m.isfile()]
    assert files and all(m.isfile() or m.isdir() for m in members)
    assert all(not m.name.startswith(("/", "..")) and ".." not in Path(m.name).parts for m in members)
    assert all(re.search(r"-seed\d+\.json$|pirates\.json$", m.name) for m in files)  # the per-run studies


def test_every_observer_bundle_is_in_the_index():
    assert BUNDLES
    for bundle in BUNDLES:
        assert f"`{bundle.relative_to(RESULTS).as_posix()}`" in INDEX, bundle


# Verifying loads every observer's weights (seconds per MB): the default run verifies the bundles up to
# 1 MB, ``-m slow`` the larger ones too.
@pytest.mark.parametrize("bundle", [pytest.param(b, marks=pytest.mark.slow) if b.stat().st_size > 1_000_000 else b
                                    for b in BUNDLES], ids=lambda p: p.relative_to(RESULTS).as_posix())
def test_an_observer_bundle_verifies(bundle):
    from dpp.game.observer_bundle import verify_bundle

    manifest = verify_bundle(bundle)  # every file's SHA-256 and weight hash, or it raises
    assert manifest["observers"]
