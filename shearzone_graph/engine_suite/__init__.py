"""The engine suite, shipped with the package: every engine against the oracle and known answers.

Run it from an install, on the package's engines::

    pytest --pyargs shearzone_graph.engine_suite

or on an installed engine of another distribution (beside the ``scipy`` oracle), as
networkx's suite runs on a backend with ``NETWORKX_TEST_BACKEND``::

    SHEARZONE_TEST_ENGINE=NAME pytest --pyargs shearzone_graph.engine_suite

It needs the ``test`` extra (pytest, hypothesis). Tests marked ``slow`` run in a bounded
quick form; ``SHEARZONE_FULL=1`` runs them at full size. The checkout's ``tests/unit``
runs the same tests (``make test``).
"""
