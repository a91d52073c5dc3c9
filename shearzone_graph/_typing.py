"""Type aliases of the public API (for annotations; nothing here runs at import)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Union

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:  # pragma: no cover
    from .engines.base import Engine

__all__ = ["ArrayLike", "SeedLike", "EngineLike", "ProgressLike"]

#: What ``rng=``/``seed=`` accepts: an integer, a SeedSequence, a Generator, or None.
SeedLike = Union[int, np.random.SeedSequence, np.random.Generator, None]
#: An engine's registered name (``"scipy"``, ``"auto"`` ...) or an Engine instance.
EngineLike = Union[str, "Engine"]
#: ``progress=``: True, False, or None (a bar only on a terminal).
ProgressLike = Union[bool, None]
