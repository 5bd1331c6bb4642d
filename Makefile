# One command each: `make demo` installs and runs the default scenario, `make test` installs and tests.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

.PHONY: install browser demo test test-fast docs manhattan bench
install: $(STAMP)

demo: $(STAMP)  ## the embedded default scenario (synthetic city), run directory in runs/default
	$(VENV)/bin/starsplus run

BROWSER ?= yes
browser:  ## Debian's Chromium for the browser tests of the report and animation (they skip without it); BROWSER=no skips this
	@[ "$(BROWSER)" = no ] || command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "make: installing Debian's chromium system-wide (apt-get) for the browser tests; make test BROWSER=no skips it"; \
	    export DEBIAN_FRONTEND=noninteractive; \
	    apt-get install -y -q chromium >/dev/null 2>&1 || \
	    { apt-get update -q >/dev/null 2>&1 && apt-get install -y -q chromium >/dev/null 2>&1; } || \
	    echo "could not install chromium: the browser tests will skip"; \
	  else echo "chromium not found (as root: apt-get install chromium): the browser tests will skip"; fi; }

test: $(STAMP) browser  ## the type checker on src/, then the whole test suite (real-data tests skip when ../shared/data is absent)
	$(PY) -m mypy src
	$(PY) -m pytest -q -ra

test-fast: $(STAMP)  ## the fast tier: every test not marked slow (no type checker, no browser install), under 2 minutes warm
	$(PY) -m pytest -q -m "not slow"

docs: $(STAMP)  ## the API reference (HTML from the docstrings, pdoc) in docs/api/; fails on any pdoc warning
	$(PY) docs/build_api.py docs/api

manhattan: $(STAMP)  ## the real Manhattan Sunday, then its audit
	$(VENV)/bin/starsplus run manhattan_sunday --out runs/manhattan-sunday
	$(VENV)/bin/starsplus audit runs/manhattan-sunday

bench: $(STAMP)  ## the end-to-end benchmark of docs/benchmarks.md
	$(PY) benchmarks/bench_core.py
