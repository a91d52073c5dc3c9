"""Type aliases of the public API (for annotations; nothing here runs at import)."""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["ArrayLike", "SeedLike", "ProgressLike"]

#: What ``rng=``/``seed=`` accepts: an integer, a SeedSequence, a Generator, or None.
SeedLike = Union[int, np.random.SeedSequence, np.random.Generator, None]
# EngineLike (an engine's name or an instance) is beside Engine: engines/base.py.
#: ``progress=``: True, False, or None (a bar only on a terminal).
ProgressLike = Union[bool, None]
