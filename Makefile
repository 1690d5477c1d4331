# GaitNet on ROS 2: `make demo` runs the graph, `make test` runs the suite.
SHELL := /bin/bash
ENV := source env.sh &&
PYTEST_ARGS ?=

.PHONY: setup setup-check demo test test-fast lint bench clean

setup:
	@bash tools/setup.sh

# The portable set-up test: a venv in a temporary folder from PyPI alone (no local wheel
# folder, pip's config and find-links off), importing torch, mujoco and rclpy. Downloads GBs.
setup-check:
	@bash tools/setup_portable_check.sh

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
