"""The software and machine a run was made on, as one JSON-plain dict (:func:`environment`).

Run headers record it under ``environment`` and ``python -m dpp --version --verbose`` prints it.  A
learned observer's pretrained weights, and so every number of a run against it, depend on the machine
as well as on the code and the seed: torch picks its CPU kernels by the processor's instruction set
(``cpu_capability``, overridable with ``ATEN_CPU_CAPABILITY``), and MKL its code path (``MKL_CBWR``).
Two runs of one command agree bit for bit only where this block agrees on versions and capability
(docs/reproducibility.md).

The function never imports torch: its version is read from the installed package's metadata, and its
CPU capability and thread counts are reported only when torch is already loaded (``torch_loaded``);
otherwise they are None.  So the core still starts without torch, and a run that never needs torch (a
cost-based observer against a static agent) does not load it to describe itself.

Examples
--------
>>> env = environment()
>>> [k for k in ("python", "numpy", "torch", "torch_cpu_capability", "machine") if k in env]
['python', 'numpy', 'torch', 'torch_cpu_capability', 'machine']
>>> env["python"].count(".") >= 2 and isinstance(env["env"], dict)
True
"""

from __future__ import annotations

import os
import platform
import sys
from functools import lru_cache
from importlib import metadata

__all__ = ["ENVIRONMENT_VARIABLES", "environment", "format_environment"]

#: Environment variables that change which kernels or how many threads the numerical libraries use;
#: recorded when set.
ENVIRONMENT_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS",
                         "ATEN_CPU_CAPABILITY", "MKL_CBWR", "CUBLAS_WORKSPACE_CONFIG")

#: The packages whose versions are recorded (installed distribution names).
_PACKAGES = ("numpy", "scipy", "numba", "torch")


@lru_cache(maxsize=None)
def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


@lru_cache(maxsize=1)
def _cpu_model() -> str | None:
    """The processor's model name: ``/proc/cpuinfo`` on Linux, ``platform.processor()`` elsewhere."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                if key.strip() in ("model name", "Model", "Hardware"):
                    return value.strip() or None
    except OSError:
        pass
    return platform.processor() or None


def _cpu_generation() -> str | None:
    """The processor's family and model numbers (``/proc/cpuinfo``: ``"family 26 model 2"``), which tell
    apart generations that share a model name (two "AMD EPYC" of different generations round torch's
    float32 kernels differently); None where the system does not say."""
    facts: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                key, _, value = line.partition(":")
                key = key.strip()
                if key in ("cpu family", "model") and key not in facts:
                    facts[key] = value.strip()
                if not line.strip() and facts:
                    break
    except OSError:
        return None
    if "cpu family" not in facts:
        return None
    return f"family {facts['cpu family']} model {facts.get('model', '?')}"


def environment(load_torch: bool = False) -> dict:
    """The software and machine of this process (module docstring).

    Parameters
    ----------
    load_torch : bool
        Import torch (when installed) to report its CPU capability and threads even if nothing loaded
        it yet (``python -m dpp --version --verbose`` does; run headers do not).

    Returns
    -------
    dict
        JSON-plain: ``python`` (version), ``implementation``, ``numpy``, ``scipy``, ``numba``, ``torch``
        (installed versions, None when not installed), ``torch_loaded`` (whether torch is imported in this
        process), ``torch_cpu_capability`` (``torch.backends.cpu.get_cpu_capability()``),
        ``torch_threads`` and ``torch_interop_threads`` (None unless torch is loaded), ``env`` (the
        :data:`ENVIRONMENT_VARIABLES` that are set, by name), ``machine`` and ``system``
        (``platform.machine()``, ``platform.system()``), ``cpu_model``, ``cpu_generation`` (family and
        model numbers, where the system says) and ``cpu_count``.
    """
    out: dict = {"python": platform.python_version(), "implementation": platform.python_implementation()}
    for name in _PACKAGES:
        out[name] = _version(name)
    if load_torch and out["torch"] is not None and "torch" not in sys.modules:
        import torch  # noqa: F401  (asked for: its capability and threads)
    torch = sys.modules.get("torch")
    out["torch_loaded"] = torch is not None
    out["torch_cpu_capability"] = out["torch_threads"] = out["torch_interop_threads"] = None
    if torch is not None:
        try:
            out["torch_cpu_capability"] = str(torch.backends.cpu.get_cpu_capability())
        except Exception:  # older torch: no such function
            pass
        try:
            out["torch_threads"] = int(torch.get_num_threads())
            out["torch_interop_threads"] = int(torch.get_num_interop_threads())
        except Exception:  # a partly initialised torch
            pass
    out["env"] = {k: os.environ[k] for k in ENVIRONMENT_VARIABLES if k in os.environ}
    out["machine"] = platform.machine()
    out["system"] = platform.system()
    out["cpu_model"] = _cpu_model()
    out["cpu_generation"] = _cpu_generation()
    out["cpu_count"] = os.cpu_count()
    return out


def format_environment(env: dict | None = None) -> str:
    """``env`` (default :func:`environment` with torch loaded) as ``key: value`` lines, the environment variables last.

    Examples
    --------
    >>> print(format_environment({"python": "3.12.1", "torch": None, "env": {"MKL_CBWR": "AVX2"}}))
    python: 3.12.1
    torch: -
    env MKL_CBWR: AVX2
    """
    env = environment(load_torch=True) if env is None else env
    lines = [f"{k}: {'-' if v is None else v}" for k, v in env.items() if k != "env"]
    lines += [f"env {k}: {v}" for k, v in (env.get("env") or {}).items()]
    return "\n".join(lines)
