"""What every worker of a local process pool needs, loaded once, in the fork server.

:class:`~shearzone_graph.executor.LocalExecutor` starts its workers from a fork
server that imports this module first. Importing it runs two bands of the
engines a sweep's ``"auto"`` picks (free and directed) on a tiny scene and
analyses them: the package and the libraries a run uses are imported, and numba
is set up and its cached kernels loaded (about 1 s of CPU that each worker
would otherwise spend for itself). The workers forked afterwards start with all
of it. The results are thrown away; nothing here changes what a run computes,
and a failure here (numba missing) only leaves the loading to the workers.
"""

import logging

from ._warmup import FORKSERVER_RUNS, run_engines

# The process that starts the pool has reported any engine plugin that fails to load (once,
# and not under -q); the fork server and the workers forked from it read the same entry
# points, and do not report them again.
logging.getLogger("shearzone_graph.engines").setLevel(logging.ERROR)

run_engines(FORKSERVER_RUNS, bands=2)
