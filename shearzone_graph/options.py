"""The options of a run, as one record checked once: :class:`RunOptions`.

``simulate``, ``run_replicas`` and :class:`~shearzone_graph.Simulation` take these as
keyword-only arguments (or as ``options=RunOptions(...)``), check them here, and record them
in the result (``SimulationResult.options``, ``to_dict()``), in checkpoints and, where they
differ from the defaults, in the result store's run key.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from numbers import Integral

import numpy as np

from .observables.registry import DEFAULT_OBSERVE, REGISTRY

__all__ = ["RunOptions", "check_count", "MAX_BANDS", "TIE_CONVENTIONS", "DEFAULT_OBSERVE"]

#: The most bands one run is asked for. A band costs at least tens of microseconds on the
#: smallest lattice, so 10^9 bands are days of work: a larger number is a mistake (10**12
#: typed for 10**2), not a run.
MAX_BANDS = 10**9

#: How a band whose final step ties between ``k`` targets enters the fields: ``share``
#: (1/k each, the default), ``canonical`` (the chosen end only), ``outer`` (the last only).
TIE_CONVENTIONS = ("share", "canonical", "outer")



def check_count(name: str, value, minimum: int, maximum: int | None = None) -> int:
    """``value`` as an int, or a ``ValueError`` naming ``name`` and the value.

    The package's one rule for counts (bands, replicas, jobs, ``max_blocks``,
    ``min_burn_in``, the counts in a checkpoint; a TOML file's ``bands`` and ``replicas``
    are meant to go through it too): an integral float (``2000.0``, as TOML or a
    computation may give it) is taken; ``2.5``, ``"10"``, ``True``, NaN and infinities are
    not. Seeds are not counts: they must be integers (``seed_sequence``).

    Examples
    --------
    >>> check_count("bands", 2000.0, 1)
    2000
    >>> check_count("bands", 2.5, 1)
    Traceback (most recent call last):
    ...
    ValueError: bands must be an integer, got 2.5
    """
    if isinstance(value, bool) or not isinstance(value, Integral):
        if isinstance(value, (float, np.floating)) and math.isfinite(value) \
                and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        shown = value if value.bit_length() < 200 else f"an integer of {value.bit_length()} bits"
        raise ValueError(f"{name} must be <= {maximum}, got {shown}")
    return value


@dataclass(frozen=True)
class RunOptions:
    """How a run is made, beside its scene and its seed.

    Parameters
    ----------
    bands : int
        Bands in all, burn-in included (1 to :data:`MAX_BANDS`).
    engine : str
        The engine's name (``"auto"`` is resolved by the run; the result records the
        engine that ran).
    observe : tuple of str
        What to accumulate: a subset of :data:`DEFAULT_OBSERVE`, in that order.
    ties : {"share", "canonical", "outer"}
        The tie convention of the fields (:data:`TIE_CONVENTIONS`).
    max_blocks : int
        Blocks kept for burn-in and error bars (2 to 10^4).

    Examples
    --------
    >>> RunOptions(bands=400, ties="canonical").to_dict()["ties"]
    'canonical'
    >>> RunOptions(bands=2.5)
    Traceback (most recent call last):
    ...
    ValueError: bands must be an integer, got 2.5
    """

    bands: int = 2000
    engine: str = "scipy"
    observe: tuple = DEFAULT_OBSERVE
    ties: str = "share"
    max_blocks: int = 16

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        set_("bands", check_count("bands", self.bands, 1, MAX_BANDS))
        set_("max_blocks", check_count("max_blocks", self.max_blocks, 2, 10**4))
        if not isinstance(self.engine, str) or not self.engine:
            raise ValueError(f"engine must be an engine's name, got {self.engine!r}")
        if not isinstance(self.ties, str) or self.ties not in TIE_CONVENTIONS:
            raise ValueError(f"ties must be one of {', '.join(map(repr, TIE_CONVENTIONS))}; "
                             f"got {self.ties!r}")
        observe = self.observe
        if isinstance(observe, str):
            raise ValueError(f"observe must be a collection of names, not the string "
                             f"{observe!r}; e.g. observe=({observe!r},)")
        try:
            observe = tuple(observe)
        except TypeError:
            raise ValueError(f"observe must be a collection of names, got {observe!r}") from None
        bad = [o for o in observe if o not in REGISTRY]
        if bad:
            raise ValueError(f"observe must be among {', '.join(REGISTRY)}; "
                             f"got {bad[0]!r}")
        set_("observe", tuple(o for o in REGISTRY if o in observe))

    def to_dict(self) -> dict:
        """The options as a JSON-ready dict (``observe`` as a list).

        Returns
        -------
        dict
            One key per field.
        """
        d = asdict(self)
        d["observe"] = list(self.observe)
        return d

    def key_fields(self) -> dict:
        """The options that differ from their defaults, for a stored run's key.

        Beside scene, bands, seed and engine, only these enter the key, so that the keys of
        runs with default options stay as they were.

        Returns
        -------
        dict
            ``observe``, ``ties`` and ``max_blocks`` where they differ from the defaults.
        """
        default = RunOptions()
        return {k: v for k, v in self.to_dict().items()
                if k in ("observe", "ties", "max_blocks") and v != default.to_dict()[k]}
