# One-command set-up for stewart_ros.  `make demo` / `make test` on a fresh
# machine create .venv (CPython 3.12, needed by the ROS 2 Jazzy wheels) and
# install everything from PyPI first.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed

.PHONY: all venv test demo bench clean
all: test

venv: $(STAMP)

$(PY):
	@py="$$(scripts/find_python312.sh)" && \
	  echo "Creating $(VENV) with $$py" && \
	  "$$py" -m venv --clear $(VENV)

# Reinstall only when a dependency declaration changes.
$(STAMP): requirements.txt setup.py setup.cfg package.xml | $(PY)
	$(PY) -m pip install -r requirements.txt
	# --no-build-isolation: build with the pinned setuptools (<80 for colcon)
	# instead of fetching the newest one into an isolated build env.
	$(PY) -m pip install --no-deps --no-build-isolation -e .
	touch $@

test: venv
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(PY) -m pytest -q test

demo: venv
	$(VENV)/bin/stewart-ros paper -o out/paper

bench: venv
	$(PY) bench/bench_model.py

clean:
	rm -rf $(VENV) build install log out .test_artifacts .pytest_cache *.egg-info
	find . -name __pycache__ -type d -prune -not -path './.git/*' -exec rm -rf {} +
