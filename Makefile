# Two commands set everything up on a fresh machine: `make demo` and `make test`.
# Both create the virtual environment .venv on first use.

PYTHON ?= python3
VENV ?= .venv
# The CPU build of PyTorch by default. On a machine where `pip install torch==2.13.0`
# resolves to a CUDA build (PyPI on Linux), that is what you get; to choose a build
# explicitly, pass extra pip arguments, e.g.
#   make TORCH_PIP_ARGS="--index-url <your PyTorch wheel index>" test
TORCH_SPEC ?= torch==2.13.0
TORCH_PIP_ARGS ?=
DEMO_OUT ?= outputs/demo

BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv demo test lint format benchmark clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet $(TORCH_PIP_ARGS) "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[dev,rl,rerun]"
	touch $(STAMP)

# The main job: hybrid MPPI with the bundled GNN on the paper's flat obstacle course,
# with navigate's defaults (the tuned preset: with the bundled model seed 0 reaches the goal
# in 282 s, seeds 0-4 5 of 5: docs/results/oracle_data/), and a video at 5x real time; 600 s of
# simulated time (the course allows 1200) keeps it within 10 minutes.
demo: $(STAMP)
	MUJOCO_GL=egl $(BIN)/tensegrity-mpc navigate --course flat_obstacles --controller hybrid \
		--seed 0 --time-limit 600 --video --video-period 0.5 \
		--out $(DEMO_OUT)

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	$(BIN)/lint-imports
	MUJOCO_GL=egl $(BIN)/python -m pytest -q

format: $(STAMP)
	$(BIN)/ruff check --fix src tests benchmarks examples
	$(BIN)/ruff format src tests benchmarks examples

benchmark: $(STAMP)
	$(BIN)/python benchmarks/simulator_speed.py
	$(BIN)/python benchmarks/rollout_speed.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
