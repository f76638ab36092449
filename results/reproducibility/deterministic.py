"""``python -m dpp`` with ``torch.use_deterministic_algorithms(True)`` set first (issue 31 item 4: does the
switch change anything, or cost anything, on CPU?).  Usage: ``python results/reproducibility/deterministic.py
experiment ...`` (the arguments of ``python -m dpp``); run it with ``--workers 0`` so that the runs are in
this process."""

import runpy
import sys

import torch

torch.use_deterministic_algorithms(True)
sys.argv[0] = "dpp"
runpy.run_module("dpp", run_name="__main__", alter_sys=True)
