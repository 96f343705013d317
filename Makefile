# One-command set-up for stewart_ros.  `make demo` / `make test` on a fresh
# machine create .venv (CPython 3.12, needed by the ROS 2 Jazzy wheels) and
# install everything from PyPI first.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
# apt-get needs root: through sudo when make is not run as root.
SUDO    := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: all venv browser test test-fast demo bench bench-ros bench-loop clean
all: test

venv: $(STAMP)

$(PY):
	@py="$$(scripts/find_python312.sh)" && \
	  echo "Creating $(VENV) with $$py" && \
	  "$$py" -m venv --clear $(VENV)

# Reinstall only when a dependency declaration changes.
# --no-build-isolation: build the editable install with the pinned
# setuptools (<80, as colcon needs) instead of fetching the newest one.
# This is a PEP 660 editable install, which puts console scripts in
# .venv/bin: setup.cfg's [develop] script_dir only affects the legacy
# `setup.py develop` (used by `colcon build --symlink-install`).
$(STAMP): requirements.txt setup.py setup.cfg package.xml | $(PY)
	@$(PY) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' || \
	  { echo "$(VENV) is not CPython 3.12 (the ROS 2 Jazzy wheels need it): rm -rf $(VENV) and run make again"; exit 1; }
	$(PY) -m pip install -r requirements.txt
	$(PY) -m pip install --no-deps --no-build-isolation -e .
	$(PY) -m stewart_ros.apps.warmup --envs
	touch $@

# Headless Chromium (Debian's) and playwright-core for the Rerun web-viewer screenshot test.
browser: tools/browser/node_modules/.installed
tools/browser/node_modules/.installed: tools/browser/package.json tools/browser/package-lock.json
	@missing="$$(command -v chromium >/dev/null || echo chromium) $$(command -v npm >/dev/null || echo nodejs npm)"; \
	  if [ -n "$$(echo $$missing)" ]; then \
	    echo "Installing $$missing (Debian packages)"; \
	    $(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  fi
	cd tools/browser && npm ci --no-audit --no-fund
	touch $@

test: venv browser
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest -q --durations=15 test

# The fast tier: every test that starts neither rclpy nor a process (test/support/tiers.py), < 60 s
# with a warm numba cache; it stops at the first failure.
test-fast: venv
	$(PY) -m pytest -q -x -m "not dds" --durations=5 test

# The main job: the paper's experiments offline, then its Section IV example over ROS 2.
demo: venv browser
	$(VENV)/bin/stewart-ros paper -o out/paper
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(VENV)/bin/stewart-ros demo -o out/demo

# The model against MuJoCo on the same mechanism: tables, and out/bench/model_cost_accuracy.png; then
# many runs at once: rollout against mujoco.rollout, batches against one run's compiled loop, threads,
# the sweep's overhead on its kernels (in process and on a LocalCluster) and its peak RSS
# (BENCH_ARGS=--quick for smaller batches).
bench: venv
	$(PY) bench/bench_model.py --png out/bench/model_cost_accuracy.png
	$(PY) bench/bench_batch.py $(BENCH_ARGS)

# The ROS 2 system: lockstep speed, tracking, realtime RTF and latency (BENCH_ARGS=--quick for a short run).
bench-ros: venv
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) bench/bench_ros.py $(BENCH_ARGS)

# The 1 kHz loop's CPU against one RK4 step + one inverse dynamics, in-process and over DDS, and 60 s
# of the realtime loop (real-time factor, tracking).
bench-loop: venv
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) bench/bench_loop.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) build install log out .test_artifacts .pytest_cache *.egg-info
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
