"""Engine benchmarks: a thin entry point to ``shearzone bench`` (shearzone_graph/bench.py)."""

from shearzone_graph.bench import main

if __name__ == "__main__":
    main()
