# amscr_ros: one-command set-up, tests, demo and benchmarks. See docs/setup.md.
#
#   make setup   the venv in .venv with ROS 2 Jazzy, amscr_msgs and all deps (once;
#                re-runs only when requirements/, tools/setup_env.sh, setup.py or the
#                message definitions change)
#   make lint    style and types: ruff check, ruff format --check, mypy (to fix most of
#                it: .venv/bin/ruff format . and .venv/bin/ruff check --fix .)
#   make test    make lint, then the test suite (PYTEST_ARGS="-m slow", "-k name", ... are
#                passed on to pytest)
#   make demo    a simulated rig experiment
#   make bench   the benchmarks
#   make clean   remove .venv and colcon's build/, install/, log/ (keeps cache/pip)

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

VENV := .venv
PY := $(VENV)/bin/python

# The stamp's name carries a hash of what decides the installed set, so changing a pin
# gives a new stamp and a new set-up; other inputs only need to be newer than it.
REQUIREMENTS := $(sort $(wildcard requirements/*.txt))
# The ROS 2 CLI/launch bundle (tools/ros2_tools_dir.sh: ../shared/ros2-tools or
# $AMSCR_ROS2_TOOLS); a new bundle means a new set-up.
ROS2_TOOLS := $(shell bash tools/ros2_tools_dir.sh 2>/dev/null)
ROS2_TOOLS_INPUTS := $(if $(ROS2_TOOLS),$(wildcard $(ROS2_TOOLS)/install.sh $(ROS2_TOOLS)/*.tar.gz))
SETUP_HASH := $(shell (cat $(REQUIREMENTS) tools/setup_env.sh tools/venv_env.py \
	tools/ros2_tools_dir.sh; echo "$(ROS2_TOOLS)") | sha256sum | cut -c1-16)
STAMP := $(VENV)/.amscr-setup-$(SETUP_HASH)
SETUP_INPUTS := $(REQUIREMENTS) tools/setup_env.sh tools/venv_env.py tools/ros2_tools_dir.sh \
	$(ROS2_TOOLS_INPUTS) setup.py setup.cfg $(wildcard amscr_ros/model/*.c) \
	package.xml $(wildcard msg_defs/amscr_msgs/*.txt msg_defs/amscr_msgs/*.xml \
	msg_defs/amscr_msgs/msg/*.msg)

# DDS discovery stays on the loopback interface for everything started from here.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# ROS node logs go to log/ros in the repo unless you chose a place.
export ROS_LOG_DIR ?= $(CURDIR)/log/ros
# Left by the ros-wheels-bootstrapper in processes it started; it must not reach ours.
unexport _ROS_WHEELS_BOOTSTRAP_COMPLETE

# With a distribution install of ROS 2 Jazzy, commands run with it and the venv's
# colcon install of amscr_msgs sourced; with the wheels nothing needs sourcing.
export ROS_DISTRO_SETUP ?= /opt/ros/jazzy/setup.bash
ifneq ($(wildcard $(ROS_DISTRO_SETUP)),)
ROS_ENV := set +u; source $(ROS_DISTRO_SETUP); source $(VENV)/local_setup.bash; set -u;
else
ROS_ENV :=
endif

PYTEST_ARGS ?=

.PHONY: help setup lint test demo bench clean

help:
	@sed -n '3,13s/^# \{0,1\}//p' $(firstword $(MAKEFILE_LIST))

# ros2 launch finds launch files with os.walk, which does not enter a linked folder, so
# .venv/share/amscr_ros/launch is a folder of links to launch/*.py, redone when one changes.
LAUNCH_LINKS := $(VENV)/share/amscr_ros/launch/.amscr-links

setup: $(STAMP) $(LAUNCH_LINKS)

$(LAUNCH_LINKS): $(STAMP) $(wildcard launch/*.py)
	rm -rf $(VENV)/share/amscr_ros/launch
	mkdir -p $(VENV)/share/amscr_ros/launch
	for f in launch/*.py; do ln -sfn "$(CURDIR)/$$f" "$(VENV)/share/amscr_ros/launch/"; done
	touch $@

$(STAMP): $(SETUP_INPUTS)
	bash tools/setup_env.sh $@

# Style and types: the settings are in pyproject.toml. mypy runs with the ROS environment
# so that it sees the same packages as the tests in both set-up modes.
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(ROS_ENV) $(VENV)/bin/mypy

# lint first (a prerequisite, so it also runs first under make -j)
test: lint
	$(ROS_ENV) $(PY) -m pytest -q $(PYTEST_ARGS)

# The main job: the reference sweep on the simulated rig (all six nodes on loopback) for
# the conventional and the optimal linear-pattern robot, recorded under bags/, compared.
demo: setup
	$(ROS_ENV) $(VENV)/bin/amscr demo

bench: setup
	$(ROS_ENV) $(VENV)/bin/amscr bench

clean:
	rm -rf $(VENV) build install log
