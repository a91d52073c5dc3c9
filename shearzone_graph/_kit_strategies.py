"""The conformance kit's hypothesis strategies (re-exported by :mod:`shearzone_graph.testing`).

Scenes of every variant and strength fields with exact ties, zeros and wide magnitudes,
built with ``.map`` (never ``.filter``); a ``(scene, strength)`` pair is a
:class:`SceneCase`, whose repr shows the scene in full, so a failing example can be rebuilt
from hypothesis's report.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .scene import COST_RULES, PATHS, STENCILS, Scene
from .strength import strength_field

if TYPE_CHECKING:  # pragma: no cover
    from hypothesis.strategies import SearchStrategy

__all__ = ["scenes", "strength_fields", "scenes_and_fields", "SceneCase"]


# --- hypothesis strategies -------------------------------------------------------
def scenes(max_radius: int = 8, max_height: int = 6, **fixed) -> SearchStrategy:
    """Strategy for small valid scenes; keyword arguments fix fields or give strategies.

    Parameters
    ----------
    max_radius, max_height : int
        Largest ``split_radius`` and ``fill_height``.
    **fixed
        Scene fields fixed to a value or drawn from a given strategy.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of :class:`Scene`.
    """
    from hypothesis import strategies as st

    def strat(name, default):
        v = fixed.get(name, default)
        return v if hasattr(v, "example") or hasattr(v, "map") else st.just(v)

    def with_paths(paths: str):
        # a margin shapes the free lattice only (a directed Scene refuses one)
        margin = st.one_of(st.none(), st.integers(1, 4)) if paths == "free" else st.none()
        return st.builds(
            Scene,
            split_radius=strat("split_radius", st.integers(1, max_radius)),
            fill_height=strat("fill_height", st.integers(1, max_height)),
            disorder=strat("disorder", st.one_of(st.sampled_from([0.0, 0.43, 1.0]),
                                                  st.floats(0.0, 1.0))),
            stencil=strat("stencil", st.sampled_from(STENCILS)),
            paths=st.just(paths),
            cost_rule=strat("cost_rule", st.sampled_from(COST_RULES)),
            margin=strat("margin", margin),
        )

    return strat("paths", st.sampled_from(PATHS)).flatmap(with_paths)


def strength_fields(scene: Scene) -> SearchStrategy:
    """Strategy for strength fields of ``scene``: drawn, tie-heavy integers, or arbitrary.

    Built with ``.map`` (never ``.filter``): a seed becomes a drawn field; small
    integers give exact ties and zeros; floats cover wide magnitudes.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of float64 arrays of shape ``scene.shape``.
    """
    from hypothesis import strategies as st
    from hypothesis.extra import numpy as hnp

    drawn = st.integers(0, 2**32 - 1).map(lambda seed: strength_field(scene, seed))
    ties = hnp.arrays(np.int64, scene.shape, elements=st.integers(0, 3)).map(
        lambda a: a.astype(np.float64))
    scaled_ties = ties.map(lambda a: a * np.maximum(scene.u_max(), 1.0))
    # zero or normal floats: validate_strength refuses subnormal strengths
    wide = hnp.arrays(np.float64, scene.shape,
                      elements=st.one_of(st.just(0.0), st.floats(2.0 ** -1020, 1e6)))
    return st.one_of(drawn, ties, scaled_ties, wide)


class SceneCase(tuple):
    """A ``(scene, strength)`` pair that shows its scene: ``scene, u = case`` unpacks it.

    Its repr names the scene in full and the field (hypothesis prints it for a failing
    example), so a failure can be rebuilt from the report.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : ndarray
        The field ``u[r, h]``.
    """

    __slots__ = ()

    def __new__(cls, scene: Scene, strength: np.ndarray):
        return super().__new__(cls, (scene, strength))

    @property
    def scene(self) -> Scene:
        """The scene."""
        return self[0]

    @property
    def strength(self) -> np.ndarray:
        """The strength field."""
        return self[1]

    def __repr__(self) -> str:
        u = np.asarray(self[1])
        with np.printoptions(threshold=200, precision=17, linewidth=100):
            field_text = repr(u)
        return f"SceneCase({self[0].describe()}: scene={self[0]!r}, strength={field_text})"

    def _repr_pretty_(self, p, cycle) -> None:   # hypothesis and IPython print through this
        p.text(repr(self))


def scenes_and_fields(**kw) -> SearchStrategy:
    """Strategy for ``(scene, strength)`` pairs, as :class:`SceneCase` (it shows the scene).

    Parameters
    ----------
    **kw
        Passed to :func:`scenes`.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of :class:`SceneCase`, ``(Scene, ndarray)`` pairs.
    """
    import functools

    return scenes(**kw).flatmap(lambda s: strength_fields(s).map(functools.partial(SceneCase, s)))
