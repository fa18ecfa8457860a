# rimless_ros developer entry points (bare machine: only python3.11 + pip needed).
#
#   make demo        create .venv (ROS 2 Kilted from PyPI wheels) and run the demo
#   make test        the whole suite on ROS 2 Kilted (.venv); ~19 min on 2 cores
#   make test TESTS=test/test_hybrid.py     one file (or test/x.py::name, several paths)
#   make test-jazzy  the whole suite on ROS 2 Jazzy (.venv-jazzy); ~9 min (ros2 CLI tests skip)
#   make test-fast   no ROS node, nothing slow (-m "not ros and not slow"); ~3 min
#   make ci          both suites, as CI (.ci/run) does
#   make params      regenerate config/rimless.yaml and docs/ros.md's parameter tables
#
# Every process that starts a ROS node gets the loopback-only Fast DDS profile
# (config/fastdds_loopback.xml, docs/network.md), each test run gets a random
# ROS_DOMAIN_ID (1..100) and a temporary ROS_LOG_DIR.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3.11
PYTEST_ARGS ?=
# A failed test is run once more (pytest-rerunfailures, pinned in constraints/): the ROS
# process tests can fail on a loaded 2-core machine (discovery, rare exit crashes); the
# summary lists every rerun ('R'), so flakiness stays visible.  RERUNS= turns it off.
RERUNS ?= --reruns 1 --reruns-delay 1
TESTS ?= test
VENV := .venv
VENV_JAZZY := .venv-jazzy
LINT_PATHS := rimless_ros test bench launch setup.py

# Loopback-only DDS (docs/network.md): SYSTEM_DEFAULT keeps rmw_fastrtps from replacing
# the profile's transports (LOCALHOST would bind UDP on 0.0.0.0).  Fast DDS 2.x (Jazzy)
# reads FASTRTPS_DEFAULT_PROFILES_FILE, 3.x (Kilted) FASTDDS_DEFAULT_PROFILES_FILE.
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export FASTDDS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_loopback.xml
export ROS_AUTOMATIC_DISCOVERY_RANGE := SYSTEM_DEFAULT
unexport ROS_STATIC_PEERS ROS_LOCALHOST_ONLY FASTDDS_BUILTIN_TRANSPORTS FASTRTPS_DEFAULT_PROFILES_FILE

DEPS := setup.py setup.cfg package.xml requirements/base.txt requirements/test.txt
KILTED_DEPS := $(DEPS) requirements/ros-kilted.txt constraints/kilted.txt
JAZZY_DEPS := $(DEPS) requirements/ros-jazzy.txt constraints/jazzy.txt

# $(call make_venv,DIR,ROS_REQUIREMENTS,CONSTRAINTS)
define make_venv
	test -x $(1)/bin/python || $(PYTHON) -m venv $(1)
	$(1)/bin/python -m pip install -q -c $(3) pip setuptools wheel
	$(1)/bin/python -m pip install -q -c $(3) -r $(2) -r requirements/base.txt -r requirements/test.txt
	$(1)/bin/python -m pip install -q -c $(3) --no-build-isolation --no-deps -e .
	$(call link_share,$(1))
	$(1)/bin/rerun analytics disable >/dev/null  # the viewer must not phone home
	touch $(1)/.stamp
endef

# An editable install does not install setup.py's data_files, so register the
# package in the venv's ament index by hand (like colcon --symlink-install):
# get_package_share_directory('rimless_ros') then finds config/ and launch/
# of the work tree (AMENT_PREFIX_PATH=<venv>).
define link_share
	mkdir -p $(1)/share/ament_index/resource_index/packages $(1)/share/rimless_ros
	ln -sfn $(CURDIR)/resource/rimless_ros $(1)/share/ament_index/resource_index/packages/rimless_ros
	ln -sfn $(CURDIR)/package.xml $(1)/share/rimless_ros/package.xml
	ln -sfn $(CURDIR)/config $(1)/share/rimless_ros/config
	ln -sfn $(CURDIR)/launch $(1)/share/rimless_ros/launch
endef

# $(call run_tests,DIR): fresh domain id and log dir per run, ament index = the venv.
define run_tests
	export ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( RANDOM % 100 + 1 ))}; \
	export ROS_LOG_DIR=$$(mktemp -d -t rimless-roslog.XXXXXX); \
	export AMENT_PREFIX_PATH=$(CURDIR)/$(1); \
	echo "ROS_DOMAIN_ID=$$ROS_DOMAIN_ID ROS_LOG_DIR=$$ROS_LOG_DIR"; \
	$(CURDIR)/$(1)/bin/python -m pytest -rs $(RERUNS) $(TESTS) $(PYTEST_ARGS)
endef

.PHONY: help sysdeps venv venv-jazzy demo test test-jazzy test-fast ci lint params bench clean \
	freeze freeze-jazzy

help:
	@echo "targets: venv venv-jazzy demo test test-jazzy test-fast ci lint params bench clean freeze freeze-jazzy"
	@echo "one test file: make test TESTS=test/test_hybrid.py (PYTEST_ARGS='-k name -x' ...)"

# System packages from Debian (not on PyPI): Rerun's headless viewer, used for
# screenshots (`rimless figures --png`, the screenshot smoke test), needs a
# Vulkan driver; Mesa's software one (lavapipe) works without a GPU.  The
# network-namespace test of the DDS profile (test/test_profile_netns.py) needs
# ip (iproute2) and strace.  Installed when missing and running as root with
# apt-get (CI); otherwise a note (and those tests skip with the reason).
SYSTEM_PACKAGES := mesa-vulkan-drivers iproute2 strace

sysdeps:
	@missing=""; for p in $(SYSTEM_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo "installing system packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "note: missing system packages:$$missing (headless Rerun screenshots, the netns test);" \
	         "install them with: sudo apt-get install$$missing" >&2; \
	  fi; \
	fi

venv: $(VENV)/.stamp
venv-jazzy: $(VENV_JAZZY)/.stamp

$(VENV)/.stamp: $(KILTED_DEPS)
	$(call make_venv,$(VENV),requirements/ros-kilted.txt,constraints/kilted.txt)

$(VENV_JAZZY)/.stamp: $(JAZZY_DEPS)
	$(call make_venv,$(VENV_JAZZY),requirements/ros-jazzy.txt,constraints/jazzy.txt)

demo: venv
	AMENT_PREFIX_PATH=$(CURDIR)/$(VENV) $(VENV)/bin/rimless demo

test: venv sysdeps
	@echo "== the whole suite on ROS 2 Kilted ($(TESTS)); ~19 min on 2 cores. CI also runs make test-jazzy (make ci: both)"
	$(call run_tests,$(VENV))

test-fast: venv
	@echo "== no ROS node, nothing slow, on ROS 2 Kilted ($(TESTS)); ~3 min on 2 cores"
	$(call run_tests,$(VENV)) -m "not ros and not slow"

ci:
	bash .ci/run

test-jazzy: venv-jazzy sysdeps
	@echo "== the whole suite on ROS 2 Jazzy ($(TESTS)); ~9 min on 2 cores (the ros2 CLI tests skip)"
	$(call run_tests,$(VENV_JAZZY))

lint: venv
	$(VENV)/bin/ament_flake8 $(wildcard $(LINT_PATHS))
	$(VENV)/bin/ament_pep257 $(wildcard $(LINT_PATHS))

# config/rimless.yaml and the parameter tables of docs/ros.md are rendered from the
# ParamSpec tables (rimless_ros/ros/parameters.py); test/test_param_specs.py fails when
# they drift.  The yaml goes through a temporary file: a failed render keeps the old one.
params: venv
	$(VENV)/bin/python -m rimless_ros.ros.parameters --yaml > config/rimless.yaml.tmp
	mv config/rimless.yaml.tmp config/rimless.yaml
	$(VENV)/bin/python -m rimless_ros.ros.parameters --update-docs docs/ros.md

# Runs every bench/bench_*.py script (or bench/run.py if the project has one).
bench: venv
	@export ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( RANDOM % 100 + 1 ))}; \
	export ROS_LOG_DIR=$$(mktemp -d -t rimless-roslog.XXXXXX); \
	export AMENT_PREFIX_PATH=$(CURDIR)/$(VENV); \
	if [ -f bench/run.py ]; then $(VENV)/bin/python bench/run.py; \
	else \
	  found=0; \
	  for f in bench/bench_*.py; do [ -f "$$f" ] || continue; found=1; \
	    echo "== $$f"; $(VENV)/bin/python "$$f"; done; \
	  [ $$found = 1 ] || { echo "no bench/run.py or bench/bench_*.py" >&2; exit 1; }; \
	fi

# Regenerate the pins from the working venvs (after changing requirements/).
freeze: venv
	{ echo "# pip constraints for ROS 2 Kilted (PyPI wheels), from pip freeze of a tested .venv"; \
	  $(VENV)/bin/python -m pip freeze --all --exclude-editable | grep -v '^rimless[-_]ros' | grep -v ' @ file://'; } > constraints/kilted.txt

freeze-jazzy: venv-jazzy
	{ echo "# pip constraints for ROS 2 Jazzy (PyPI wheels), from pip freeze of a tested .venv-jazzy"; \
	  $(VENV_JAZZY)/bin/python -m pip freeze --all --exclude-editable | grep -v '^rimless[-_]ros' | grep -v ' @ file://'; } > constraints/jazzy.txt

clean:
	rm -rf $(VENV) $(VENV_JAZZY) build install log .pytest_cache .hypothesis *.egg-info
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
