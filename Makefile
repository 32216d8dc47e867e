# The two commands of the README: `make demo` (main job) and `make test` (whole suite).
# Both create .venv/ and install everything on first use (scripts/setup.sh).
VENV := .venv
PY := $(VENV)/bin/python
OUT ?= out/demo

.PHONY: setup demo test lint bench clean

setup:
	@scripts/setup.sh

demo: setup
	$(VENV)/bin/mocap_graph --demo $(OUT)

test: setup
	@scripts/test.sh

lint: setup
	$(VENV)/bin/ruff check mocap_ros test
	$(VENV)/bin/mypy mocap_ros/core

bench: setup
	$(VENV)/bin/mocap_bench

clean:
	rm -rf build install log out .pytest_cache .mypy_cache .ruff_cache
