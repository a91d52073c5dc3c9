"""``python -m shearzone_graph.cli``: the ``shearzone`` command."""

import sys

from . import main

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
