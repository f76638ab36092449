"""pytest set-up for the whole run: the tests in ``tests/`` and the doctests of the packages
(``--doctest-modules`` over ``dpp``, ``planners``, ``observers``, ``learners``; see ``pyproject.toml``)."""

import importlib.util
import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# Pretrained observers are cached on disk; tests and doctests use a cache of their own, never the user's.
os.environ["DPP_CACHE_DIR"] = tempfile.mkdtemp(prefix="dpp-test-cache-")

# Modules of an optional extra are not imported for their doctests when the extra is not installed.
collect_ignore_glob = [] if importlib.util.find_spec("gymnasium") else ["dpp/envs/*"]
