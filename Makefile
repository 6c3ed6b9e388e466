# make setup: .venv with everything the demo and the tests need (idempotent, quick when done).
# make demo:  setup + the main job (offline, no server).   make test: setup + the whole suite.
# make test-package: the built wheel in fresh venvs (CI runs it after make test).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup setup-benchmarl demo test test-benchmarl test-package test-package-benchmarl docs report bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "make setup: installing torch==2.13.0, then sar-pz with every extra into $(VENV)/ (a few minutes the first time)"
	$(PY) -m pip install --quiet --disable-pip-version-check torch==2.13.0
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test,docs]'
	touch $(STAMP)
	@echo "make setup: done"

# The benchmarl extra in a venv of its own (BenchMARL pins a TorchRL older than interop's).
BVENV := .venv-benchmarl
BSTAMP := $(BVENV)/.installed

setup-benchmarl: $(BSTAMP)

$(BSTAMP): pyproject.toml Makefile
	test -x $(BVENV)/bin/python || $(PYTHON) -m venv $(BVENV)
	$(BVENV)/bin/python -m pip install --quiet --disable-pip-version-check torch==2.13.0
	$(BVENV)/bin/python -m pip install --quiet --disable-pip-version-check -e '.[benchmarl]' pytest
	touch $(BSTAMP)

demo: setup
	$(VENV)/bin/sar-pz demo

# One pytest worker per core, each taking whole files (module fixtures are built once per file).
test: setup
	$(PY) -m pytest -q -n auto --dist loadfile

# The BenchMARL tests (bench marl --quick included) in the benchmarl venv, and the docs' BenchMARL
# blocks (the MARL page's recipe) run by the suite's docs test in that venv: about a minute (CI runs it).
test-benchmarl: setup setup-benchmarl
	$(BVENV)/bin/python -m pytest -q -p no:cacheprovider tests/test_benchmarl.py
	$(PY) -m pytest -q tests/test_docs.py -k "python_blocks and benchmarl"

# The built wheel with [benchmarl] in a fresh venv runs the recipe and bench marl --quick (15 minutes).
test-package-benchmarl: setup
	$(PY) -m pytest -q -m benchmarl tests/test_package.py

# The wheel installed into fresh venvs outside the repository (core alone; [language]): minutes.
test-package: setup
	$(PY) -m pytest -q -m "package and not benchmarl" tests/test_package.py

# The docs site, strictly (a broken link or reference fails): site/index.html.
docs: setup
	$(VENV)/bin/mkdocs build --strict --site-dir site

# The results pages of the docs, regenerated from benchmarks/results/*.json.
report: setup
	$(VENV)/bin/sar-pz report

bench: setup
	$(PY) -m sar_pz.bench.throughput

clean:
	rm -rf $(VENV) $(BVENV) build site *.egg-info .pytest_cache
