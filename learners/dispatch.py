"""The factories of the learned agents under the module name the registry of the repeated game refers to
(``"learners.dispatch:make_demp"``); they are :mod:`learners.factories`' (a re-export, no code)."""

from __future__ import annotations

from .factories import make_demp, make_demp_fo, make_frozen, make_naive

__all__ = ["make_frozen", "make_naive", "make_demp", "make_demp_fo"]
