"""The engine suite of shearzone_graph/engine_suite/test_engines.py, run by the checkout's ``make test``.

The tests live in the package so that an engine author can run them from an install
(``SHEARZONE_TEST_ENGINE=NAME pytest --pyargs shearzone_graph.engine_suite``); this module
collects them here.
"""

from shearzone_graph.engine_suite.test_engines import *  # noqa: F401,F403
