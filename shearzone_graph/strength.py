"""Strength fields: drawn from a scene, or supplied by the caller and validated.

``u(r, h) = u_max(r, h) * (alpha + (1 - alpha) * xi)``, ``xi`` uniform in
[0, 1), ``u_max = r^2 (H - h)``. ``u_max`` vanishes on the surface and on the
axis, so zero strengths are normal, not a corner case.
"""

from __future__ import annotations

import numpy as np

from ._typing import ArrayLike, SeedLike
from .rules import strength_rule
from .scene import Scene

__all__ = ["strength_field", "strength_from_xi", "validate_strength", "as_rng"]


def as_rng(rng=None) -> np.random.Generator:
    """Convert ``rng`` (Generator, int seed, SeedSequence or None) once (SPEC 7)."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(rng)


def strength_from_xi(scene: Scene, xi: np.ndarray) -> np.ndarray:
    """Strengths from uniform variates ``xi`` (same ``[r, h]`` shape)."""
    return strength_rule.from_xi(scene.u_max(), scene.disorder, xi)


def strength_field(scene: Scene, rng: SeedLike = None) -> np.ndarray:
    """Draw a strength field for ``scene``, indexed ``[r, h]``.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    rng : int, SeedSequence, Generator or None
        Seed or generator of the uniform draws ``xi``.

    Returns
    -------
    ndarray, shape ``scene.shape``
        ``u = u_max (alpha + (1 - alpha) xi)``, the scene's strength rule.

    Examples
    --------
    >>> s = Scene(split_radius=4, fill_height=3, disorder=1.0, paths="directed")
    >>> strength_field(s, rng=1)[:, 0]
    array([ 0.,  3., 12., 27., 48.])
    """
    rng = as_rng(rng)
    xi = rng.random(scene.shape)
    return strength_from_xi(scene, xi)


def validate_strength(scene: Scene, strength: ArrayLike, name: str = "strength") -> np.ndarray:
    """Return ``strength`` as a C-contiguous float64 ``[r, h]`` array, or raise.

    Both graph libraries give wrong answers on NaN, infinite or negative
    weights without an error, so they are refused here, at the boundary.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]``.
    name : str
        How the array is named in error messages.

    Returns
    -------
    ndarray of float64
        The validated field.

    Raises
    ------
    ValueError
        Naming the problem: wrong shape, non-numeric dtype, NaN, infinite or
        negative values.
    """
    if np.ma.isMaskedArray(strength) and np.ma.getmaskarray(strength).any():
        # np.asarray would silently use the data under the mask
        raise ValueError(f"{name} has masked entries; give a plain array (fill them first)")
    arr = np.asarray(strength)
    # timedelta64 counts as a number to numpy, but durations are not strengths
    if arr.dtype == object or arr.dtype.kind == "m" or not (
            np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name} must be a numeric array, got dtype {arr.dtype}")
    if np.iscomplexobj(arr):
        raise ValueError(f"{name} must be real, got dtype {arr.dtype}")
    if arr.shape != scene.shape:
        raise ValueError(f"{name} must have the lattice shape {scene.shape} ([r, h]), "
                         f"got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        r, h = np.argwhere(bad)[0]
        raise ValueError(f"{name} must be finite; {name}[{r}, {h}] = {arr[r, h]!r}")
    neg = arr < 0
    if neg.any():
        r, h = np.argwhere(neg)[0]
        raise ValueError(f"{name} must be >= 0; {name}[{r}, {h}] = {arr[r, h]!r}")
    return arr
