# octonav developer entry points. Idempotent and quick when already set up; works as root or as a normal
# user (apt-get through sudo then). `make demo` and `make test` do every set-up step on a fresh Debian 12.
SHELL := /bin/bash
.DEFAULT_GOAL := test

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# The embedded database needs the server and PostGIS; with DATABASE_URL set they are not needed.
APT_PACKAGES := python3-venv $(if $(DATABASE_URL),,postgresql-15 postgresql-15-postgis-3)
# The viewer's browser test drives headless Chromium; only `make test` needs it.
TEST_APT_PACKAGES := chromium fonts-dejavu-core
# bench/api.py loads the API with wrk (a C load generator: a Python client would take the server's cores).
BENCH_APT_PACKAGES := wrk

.PHONY: system-packages venv db test test-fast demo bench lint clean distclean

system-packages:
	@missing=""; \
	for package in $(APT_PACKAGES) $(EXTRA_APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' "$$package" 2>/dev/null | grep -q "ok installed" || missing="$$missing $$package"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if ! command -v apt-get >/dev/null; then \
	    echo "missing packages:$$missing (no apt-get here: install them by hand or set DATABASE_URL)" >&2; exit 1; \
	  fi; \
	  echo "installing$$missing"; \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get update -q && \
	  $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $$missing; \
	fi

# Re-installs only when pyproject.toml changed since the last install.
$(VENV)/.installed: pyproject.toml | system-packages
	[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -e '.[service,sim,viewer,plot,dev]'
	touch $@

venv: system-packages $(VENV)/.installed

db: venv
	@if [ -z "$$DATABASE_URL" ]; then $(PY) -m app.db.embedded start >/dev/null; fi
	$(PY) -m app.db.migrate

# the edit loop: unit, property and doctests, no database, no simulated scans, nothing marked slow; property
# tests run a tenth of their examples (tests/hypothesis_profiles.py)
test-fast: venv
	$(VENV)/bin/pytest -q -x -m "not slow and not db" --hypothesis-profile=fast --ignore-glob='tests/test_sim_*' \
	  --ignore=tests/test_real_captures.py --ignore=tests/test_generalization_smoke.py

test: db
	@$(MAKE) --no-print-directory system-packages EXTRA_APT_PACKAGES="$(TEST_APT_PACKAGES)"
	$(VENV)/bin/pytest -q

demo: db
	$(VENV)/bin/octonav demo

# Every benchmark runs; the target fails at the end when any of them missed one of its targets.
bench: db
	@$(MAKE) --no-print-directory system-packages EXTRA_APT_PACKAGES="$(BENCH_APT_PACKAGES)"
	@missed=""; for script in bench/octree.py bench/pipeline.py bench/graph.py bench/routing.py bench/api.py bench/suite.py bench/generalization.py; do \
	  echo "== $$script"; $(PY) "$$script" || missed="$$missed $$script"; \
	done; \
	if [ -n "$$missed" ]; then echo "targets missed in:$$missed" >&2; exit 1; fi

lint: venv
	$(VENV)/bin/ruff check app tests bench migrations
	$(VENV)/bin/mypy

# Stops the embedded cluster and removes caches; its data survive (distclean removes them).
clean:
	@if [ -x $(PY) ]; then $(PY) -m app.db.embedded stop || true; fi
	rm -rf .pytest_cache .mypy_cache .ruff_cache .hypothesis *.egg-info out
	find . -name __pycache__ -type d -not -path './$(VENV)/*' -prune -exec rm -rf {} +

distclean: clean
	@if [ -x $(PY) ]; then $(PY) -m app.db.embedded destroy || true; fi
	rm -rf $(VENV) .pgdata .octonav-data
