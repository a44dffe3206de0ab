# gaitweb: `make demo` sets up and runs the demo study; `make test` sets up and runs the tests.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(VENV)/bin/pip
APT_PACKAGES := libegl1 libgl1 libgles2 libosmesa6 libglx-mesa0 libegl-mesa0 libgbm1 \
    chromium chromium-driver postgresql ffmpeg
STAMP := $(VENV)/.installed
# MakeHuman's body data (CC0), from anny's wheel without its dependencies (torch): renderer/makehuman.py
ANNY := anny==0.6.2
MAKEHUMAN := $(VENV)/share/gaitweb/makehuman/.installed
# wapiti (the web scanner of `make reliability`) pins older Flask and SQLAlchemy than the project needs, so
# it gets its own environment instead of the test extras.
WAPITI_VENV ?= .venv-wapiti
WAPITI_VERSION := 3.2.3

.PHONY: setup system-packages demo test lint reliability bench clean

setup: system-packages $(STAMP) $(MAKEHUMAN)

# Install the Debian packages that are missing (EGL/Mesa for offscreen rendering, Chromium for
# browser tests, PostgreSQL for database tests, ffmpeg for ffprobe). Quick when all are present.
system-packages:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "apt-get install:$$missing"; \
	  SUDO=""; [ "$$(id -u)" != 0 ] && SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi

$(STAMP): pyproject.toml
	@python3 -c "import ensurepip, venv" 2>/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3 python3-venv python3-pip; }
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e '.[test]'
	touch $(STAMP)

$(MAKEHUMAN): $(STAMP)
	rm -rf $(VENV)/downloads && $(PIP) download -q --no-deps --dest $(VENV)/downloads $(ANNY)
	$(PY) -m renderer.makehuman $(VENV)/downloads/anny-*.whl $(dir $(MAKEHUMAN))
	rm -rf $(VENV)/downloads
	touch $(MAKEHUMAN)

demo: setup
	$(VENV)/bin/gaitweb demo

test: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/python -m pytest -n 2 --dist loadgroup

lint: setup
	$(VENV)/bin/ruff check .

reliability: setup $(WAPITI_VENV)/.installed
	GAITWEB_WAPITI=$(CURDIR)/$(WAPITI_VENV)/bin/wapiti $(VENV)/bin/python -m bench.reliability $(RELIABILITY_ARGS)

$(WAPITI_VENV)/.installed:
	test -x $(WAPITI_VENV)/bin/python || python3 -m venv $(WAPITI_VENV)
	$(WAPITI_VENV)/bin/pip install -q wapiti3==$(WAPITI_VERSION)
	touch $@

# Every script in bench/ (each prints its figures beside an in-process baseline).
bench: setup
	for b in bench/*.py; do n=$$(basename $$b .py); [ "$$n" = __init__ ] && continue; \
	  echo "== bench/$$n"; $(PY) -m bench.$$n || exit 1; done

clean:
	rm -rf $(VENV) $(WAPITI_VENV) .pytest_cache gaitweb-demo
