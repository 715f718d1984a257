# Two commands do all the set-up on a fresh machine: `make demo` (the main job) and `make test`.
# Both create .venv and install what they need. torch comes first, pinned to the CPU build
# that lies on this machine's disk, so that nothing later asks pip for a (multi-GB) CUDA build.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: demo test test-fast lint bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[rl,dev,video,scale]"
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m baselines.compare --out results

# Every test: the fast tier and the slow one (training, kill/resume, soak, spawn, videos).
test: $(STAMP)
	$(PY) -m pytest -q

# The edit-test loop: the tests not marked slow (under 2 minutes here).
test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# The benchmark suite (a few minutes); mink + daqp (the `bench` extra) for the IK comparison,
# installed only when missing.
bench: $(STAMP)
	$(PY) -c "import mink, daqp" 2>/dev/null || $(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/run_all.py --out results/bench --docs docs/benchmarks.md

lint: $(STAMP)
	$(PY) -m ruff check arm_envs baselines tests benchmarks
	$(PY) -m ruff format --check arm_envs baselines tests benchmarks
	$(PY) -m mypy

clean:
	rm -rf $(VENV) build *.egg-info
