# Two commands a new user needs: `make demo` and `make test`. Both create the venv when missing.
# Python 3.12 is required (lerobot 0.6). PYTHON may be overridden; when the plain name does not
# run and pyenv is present, the newest installed 3.12.x pyenv version is used.
PYTHON ?= python3.12
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE ?= 1
export TOKENIZERS_PARALLELISM ?= false

.PHONY: install test test-quick demo lint format bench clean-venv

install: $(STAMP)

$(STAMP): pyproject.toml
	@set -e; \
	py="$(PYTHON)"; \
	if ! $$py -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then \
	  if command -v pyenv >/dev/null 2>&1; then \
	    v=$$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.[0-9]+)?$$' | sort -V | tail -n1); \
	    if [ -n "$$v" ]; then export PYENV_VERSION=$$v; fi; \
	  fi; \
	fi; \
	if ! $$py -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then \
	  echo "error: Python 3.12 is required (lerobot 0.6); '$$py' is missing or another version." >&2; \
	  echo "       install 3.12 (e.g. 'pyenv install 3.12') or run 'make PYTHON=/path/to/python3.12 ...'" >&2; \
	  exit 1; \
	fi; \
	if [ ! -x $(PY) ] || ! $(PY) -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then \
	  rm -rf $(VENV); $$py -m venv $(VENV); \
	fi; \
	$(PY) -m pip install -q --upgrade pip; \
	$(PY) -m pip install -q -e '.[dev]'
	@# the planner's fused CPU kernels, compiled for this CPU once (~15 s); without a compiler
	@# the planner warns and uses plain PyTorch ops
	-$(PY) -m lerobot_modem.policy.kernels
	@touch $(STAMP)

test: install
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

test-quick: install
	$(PY) -m pytest -q -m "not slow"

demo: install
	$(PY) scripts/quickstart.py

lint: install
	$(VENV)/bin/ruff check . && $(VENV)/bin/ruff format --check .

format: install
	$(VENV)/bin/ruff format . && $(VENV)/bin/ruff check --fix .

bench: install
	$(PY) scripts/bench_planner.py && $(PY) scripts/bench_update.py

clean-venv:
	rm -rf $(VENV)
