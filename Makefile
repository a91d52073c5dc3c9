# Two commands on a fresh machine with Python 3.11:
#   make run    - set up .venv, run the default scene, print its numbers, write out/default/
#   make test   - set up .venv, run the test suite (slow checks in their quick form)
# and, for students and readers:
#   make notebook - the teaching notebook in JupyterLab (installs the `notebook` extra if missing)
#   make docs     - the documentation site in out/site/ (installs the `docs` extra if missing)
PYTHON ?= $(shell command -v python3.11 2>/dev/null || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
EXTRAS := .[test,fast,dask,peers]

.PHONY: run test test-full test-baseline-cpu venv clean notebook docs docs-check docs-tools

# Bytecode is what makes the later imports fast: with --no-compile below, a module is compiled
# when it is first imported and its .pyc written then. An environment that sets
# PYTHONDONTWRITEBYTECODE (many container images do) would make every process - each test
# worker, each command a test starts - compile numpy, scipy, pandas, matplotlib and numba from
# source again, 6-9 s of CPU a process; the commands here write it.
unexport PYTHONDONTWRITEBYTECODE

# The install. uv installs the wheels in parallel, in about 10 s against pip's 35 s; it is one
# wheel from the package index, installed with the interpreter's own pip. Where that fails (no
# pip, an index uv cannot reach) pip does the same install. Either way the dependencies are not
# byte-compiled up front (pip: --no-compile): a module is compiled when first imported. Then
# numba's kernels and the dependencies' byte code are compiled once, on both cores
# (shearzone_graph/_warmup.py, 15-25 s), not again by every process that starts later.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv --without-pip $(VENV)
	@echo "installing shearzone-graph and its dependencies into $(VENV)"
	@$(PYTHON) -m pip --python $(BIN)/python install -q uv >/dev/null 2>&1 \
	  && $(BIN)/uv pip install -q --python $(BIN)/python pip -e '$(EXTRAS)' \
	  || { echo "installing with pip"; $(BIN)/python -m ensurepip >/dev/null \
	       && $(BIN)/python -m pip install -q --no-compile -e '$(EXTRAS)'; }
	-$(BIN)/python -m shearzone_graph._warmup
	touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/shearzone run --out out/default

# Two workers, one per core, each taking whole test files (--dist loadgroup: tests/conftest.py
# makes each file one group, and puts files that share a per-process cache in one): a file's
# module fixtures (the fault tests' reference store, the figures' runs, the docs' examples)
# are computed once. --no-loadscope-reorder keeps conftest's longest-first order. Plain
# `pytest` runs the same tests in one process.
PYTEST := $(BIN)/python -m pytest -n 2 --dist loadgroup --no-loadscope-reorder

test: $(STAMP)
	$(PYTEST)

test-full: $(STAMP)
	$(PYTEST) --full

# The suite with every run-time CPU dispatch forced down to its baseline (numpy's SIMD targets,
# OpenBLAS's kernel, numba's target CPU, glibc's function selection): the pasted outputs and
# the results hold there too (docs/reproducibility.md). Kernels compile again for that CPU.
test-baseline-cpu: $(STAMP)
	eval "$$($(BIN)/python -m shearzone_graph.reproducibility)" && $(PYTEST)

# The teaching notebook: docs/teaching/walkthrough.py is its source (jupytext's percent format,
# paired with walkthrough.ipynb, which git ignores): jupytext --sync writes the .ipynb from
# the newer of the two, and JupyterLab's jupytext extension saves both. JupyterLab is the
# `notebook` extra, installed on the first `make notebook` (uv, or pip where uv is missing).
# Run it without a front end: .venv/bin/jupyter execute docs/teaching/walkthrough.ipynb
NOTEBOOK := docs/teaching/walkthrough
notebook: $(STAMP)
	@$(BIN)/python -c "import jupyterlab, jupytext" 2>/dev/null \
	  || { echo "installing JupyterLab (the notebook extra) into $(VENV)"; \
	       $(BIN)/uv pip install -q --python $(BIN)/python -e '.[notebook]' 2>/dev/null \
	       || $(BIN)/python -m pip install -q -e '.[notebook]'; }
	$(BIN)/jupytext --sync $(NOTEBOOK).py
	cd $(dir $(NOTEBOOK)) && ../../$(BIN)/jupyter lab $(notdir $(NOTEBOOK)).ipynb \
	  $(if $(filter 0,$(shell id -u)),--allow-root)

# The documentation site (docs/conf.py says why Sphinx): the pages of docs/, the notebook run
# with its outputs, the API reference from the docstrings, into out/site/ (open
# out/site/index.html). The doc tools are the `docs` extra, installed on the first `make docs`.
# docs-check is CI's (.ci/run, after `make test`): the same build, strict (-W: every warning
# is an error; -n: every cross-reference must resolve), then tests/integration/test_site.py on
# it: every internal link and anchor of the HTML exists, the API reference documents every
# public name, and three pages render in headless Chromium (title, figures, navigation).
# About 1-2 minutes.
SITE   := out/site
SPHINX := $(BIN)/python -m sphinx -b html -n --keep-going -q docs $(SITE)
docs-tools: $(STAMP)
	@$(BIN)/python -c "import sphinx, myst_nb, numpydoc, pydata_sphinx_theme" 2>/dev/null \
	  || { echo "installing the doc tools (the docs extra) into $(VENV)"; \
	       $(BIN)/uv pip install -q --python $(BIN)/python -e '.[docs]' 2>/dev/null \
	       || $(BIN)/python -m pip install -q -e '.[docs]'; }

docs: docs-tools
	$(SPHINX)
	@echo "the site: $(SITE)/index.html"

docs-check: docs-tools
	rm -rf $(SITE) docs/generated
	$(SPHINX) -W
	SHEARZONE_SITE=$(SITE) $(BIN)/python -m pytest -p no:randomly -n 0 tests/integration/test_site.py

clean:
	rm -rf $(VENV) out docs/generated docs/quickstart.md docs/teaching/notebook.md
