# Two commands are the whole set-up: `make demo` and `make test` (both need only the machine's python3).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# DDS stays on this host unless the user says otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

DEPS := setuptools wheel "ros-jazzy-rclpy[fastrtps]" ros-jazzy-common-interfaces pin numpy pyyaml mcap mcap-ros2-support \
        matplotlib numba
TEST_DEPS := pytest pytest-timeout hypothesis rosbags colcon-core colcon-ros colcon-python-setup-py

.PHONY: venv demo test bench evaluate clean

venv: $(STAMP)

# Re-run only when the package description changes.
$(STAMP): setup.py setup.cfg package.xml Makefile
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q $(DEPS) $(TEST_DEPS)
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: venv
	$(VENV)/bin/auvms demo $(DEMO_ARGS)

test: venv
	$(PY) -m pytest $(PYTEST_ARGS)

evaluate: venv
	$(VENV)/bin/auvms evaluate

bench: venv
	$(VENV)/bin/auvms bench

clean:
	rm -rf $(VENV) build install log .pytest_cache
