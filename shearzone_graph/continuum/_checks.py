"""Argument checks shared by the continuum solvers."""

from __future__ import annotations

import math

__all__ = ["check_ratio", "check_kind"]


def check_ratio(H) -> float:
    H = float(H)
    if not math.isfinite(H) or H <= 0:
        raise ValueError(f"H/R_s must be a positive finite number, got {H!r}")
    return H


def check_kind(kind: str) -> str:
    if kind not in ("open", "closed"):
        raise ValueError(f"kind must be 'open' or 'closed', got {kind!r}")
    return kind
