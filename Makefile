# GaitNet on ROS 2: `make demo` runs the graph, `make test` runs the suite.
SHELL := /bin/bash
ENV := source env.sh &&
PYTEST_ARGS ?=

.PHONY: setup demo test test-fast lint bench clean

setup:
	@bash tools/setup.sh

demo: setup
	@$(ENV) python -m gaitnet_tools.demo $(DEMO_ARGS)

test: setup
	@$(ENV) python -m pytest $(PYTEST_ARGS)

test-fast: setup
	@$(ENV) python -m pytest -m 'not slow' $(PYTEST_ARGS)

lint: setup
	@$(ENV) ruff check . && codespell .

bench: setup
	@$(ENV) python -m bench $(BENCH)

clean:
	rm -rf ros2_ws/build ros2_ws/install ros2_ws/log ros2_ws/.build-sha
