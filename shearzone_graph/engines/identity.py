"""Which engine made a result: its name, the distribution it came from and their versions.

An :class:`EngineIdentity` is a small frozen value that results (``result.json``),
checkpoints and the result store record beside the package version. The package's own
engines come from the ``shearzone-graph`` distribution itself, so their version is the
package's; an engine of another distribution (an entry point) carries that
distribution's name and version, so a result can say, and the store can tell, which
release of a plugin computed it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

__all__ = ["EngineIdentity", "PACKAGE_DISTRIBUTION"]

#: The distribution the package's own engines belong to.
PACKAGE_DISTRIBUTION = "shearzone-graph"


@dataclass(frozen=True)
class EngineIdentity:
    """An engine's provenance.

    Parameters
    ----------
    name : str
        The registered name (``"scipy"``, ``"heapq"`` ...).
    distribution : str or None
        The distribution that provides it (``"shearzone-graph"`` for the package's
        own engines); None when it cannot be told (an engine registered at run time
        from code outside any installed distribution).
    version : str or None
        That distribution's version.
    package_version : str
        The version of shearzone-graph that ran it.

    Examples
    --------
    >>> i = EngineIdentity("heapq", "shearzone-example-engine", "0.1.0", "0.9.0")
    >>> i.describe()
    'heapq (shearzone-example-engine 0.1.0)'
    >>> EngineIdentity.from_dict(i.to_dict()) == i
    True
    """

    name: str
    distribution: str | None
    version: str | None
    package_version: str

    @property
    def own(self) -> bool:
        """True for the package's own engines (their version is the package's)."""
        return self.distribution == PACKAGE_DISTRIBUTION

    def to_dict(self) -> dict:
        """The four fields as a plain dict (JSON-ready).

        Returns
        -------
        dict
        """
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EngineIdentity:
        """The identity a :meth:`to_dict` record holds.

        Parameters
        ----------
        d : dict
            With ``name``, ``distribution``, ``version`` and ``package_version``.

        Returns
        -------
        EngineIdentity
        """
        return cls(str(d["name"]), None if d.get("distribution") is None else
                   str(d["distribution"]), None if d.get("version") is None else
                   str(d["version"]), str(d.get("package_version", "")))

    def provider(self) -> str:
        """``distribution version``, or ``an unknown distribution``.

        Returns
        -------
        str
        """
        if self.distribution is None:
            return "an unknown distribution"
        return f"{self.distribution} {self.version or '(no version)'}"

    def describe(self) -> str:
        """``name (distribution version)``, in one line.

        Returns
        -------
        str
        """
        return f"{self.name} ({self.provider()})"

    def same_release(self, other: EngineIdentity | None) -> bool:
        """Whether ``other`` is this engine from the same distribution and version.

        Parameters
        ----------
        other : EngineIdentity or None

        Returns
        -------
        bool
        """
        return other is not None and (self.name, self.distribution, self.version) == (
            other.name, other.distribution, other.version)
