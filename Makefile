# The two commands of the README:
#   make demo   set everything up, then run the main job on the built-in demo data
#   make test   set everything up, then run the test suite
# Both work on a fresh clone with nothing installed but Python 3.10+.

PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: setup demo test test-slow bench lint

setup:
	@PYTHON=$(PY) bash scripts/setup.sh

demo: setup
	$(BIN)/pgpose demo --out demo-out

test: setup
	$(BIN)/pytest

test-slow: setup
	$(BIN)/pytest -m slow

lint: setup
	$(BIN)/ruff check .
