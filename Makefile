# Set-up and the main jobs. Every target installs what it needs into .venv first.
SHELL := /bin/bash
VENV  ?= .venv
PY    := $(VENV)/bin/python
NP    := $(VENV)/bin/neuroplanner
STAMP := $(VENV)/.installed-stamp
OUT   ?= out

.PHONY: install test typecheck lint demo bench reproduce model model-rearrange clean model-rearrange-continuous model-blocksworld

$(STAMP): pyproject.toml .ci/constraints.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c .ci/constraints.txt torch==2.13.0
	$(PY) -m pip install -q -c .ci/constraints.txt -e ".[dev,baselines,onnx,sim,planning,ray,twoarms,rl]"
	touch $(STAMP)

install: $(STAMP)

# The type check is part of the tests: the package ships py.typed, so its hints must hold.
test: install typecheck
	$(PY) -m pytest

typecheck: install
	$(PY) -m mypy

lint: install
	$(VENV)/bin/ruff check src tests bench examples
	$(VENV)/bin/ruff format --check src tests bench examples

# The main job on built-in defaults: the dataset, the thesis's headline experiment (§4.2.5,
# 3x50 LSTM) against the thesis's numbers, and both planners in closed loop under failures.
demo: install
	$(NP) generate --out $(OUT)/demo-data --overwrite
	$(NP) show $(OUT)/demo-data --episode 0 --plot $(OUT)/demo-lengths.png
	$(NP) reproduce discrete-p0.2-3x50 --out $(OUT)/reproduce
	$(NP) rollout $(OUT)/reproduce/runs/$$($(PY) -c "from neuroplanner.experiments.registry import EXPERIMENTS as E; print(E['discrete-p0.2-3x50'].run_key)") --no-shield --episodes 2000 --p 0.2 --traces 1
	$(NP) rollout models/swap-memory --no-shield --episodes 2000 --p 0.45 --baseline expert --gif $(OUT)/demo-episode.gif --traces 1
	$(NP) rollout models/rearrange --cubes 16 --grid 10 --p 0.2 --disturb 0.05 --episodes 200 \
		--gif $(OUT)/demo-rearrange.gif
	$(NP) panda demo --out $(OUT)/demo-panda.gif

bench: install
	$(PY) bench/bench_generate.py
	$(PY) bench/bench_latency.py
	$(PY) bench/bench_rollout.py
	$(PY) bench/bench_batched.py
	$(PY) bench/rearrange_planner_latency.py models/rearrange --sizes 16x10,128x32
	$(PY) bench/bench_panda.py --episodes 4 --repeats 5
	$(PY) bench/bench_rearrange.py --model models/rearrange --quick --out $(OUT)/rearrange-bench
	$(PY) bench/bench_rearrange_continuous.py --episodes 100 --latency --out $(OUT)/rearrange-continuous
	$(PY) bench/bench_panda_rearrange.py --episodes 2 --repeats 5

reproduce: install
	$(NP) reproduce --out $(OUT)/reproduce
	$(NP) reproduce --group beyond --out $(OUT)/reproduce

# Rebuild the shipped default model (the memory-pointer-compare design) from scratch, timed.
model: install
	$(NP) generate --out $(OUT)/data-100k --episodes 100000 --p 0.2 --maxlen 30 --augment 0.05 \
		--seed 11 --overwrite
	rm -rf $(OUT)/swap-memory
	time $(NP) train --data $(OUT)/data-100k --out $(OUT)/swap-memory --core mlp --memory \
		--pointer --compare --layers 2 --units 256 --batch-size 128 --epochs 4 \
		--schedule cosine --patience 100 --threads 2 --seed 11
	mkdir -p models/swap-memory
	cp $(OUT)/swap-memory/best.safetensors $(OUT)/swap-memory/config.json \
		$(OUT)/swap-memory/metrics.csv $(OUT)/swap-memory/curves_*.png models/swap-memory/

# Rebuild the shipped rearrangement planner (trained on N <= 4, G = 10) and its self-check.
model-rearrange: install
	OMP_NUM_THREADS=1 $(NP) train --task rearrange --seed 0 --out $(OUT)/rearrange
	$(PY) bench/rearrange_selfcheck.py $(OUT)/rearrange --episodes 100 --big-episodes 100 \
		--swap-episodes 10000 --scan 100000 --json $(OUT)/rearrange/metrics.json

model-rearrange-continuous: install
	OMP_NUM_THREADS=1 $(NP) train --task rearrange --design continuous --seed 0 \
		--out $(OUT)/rearrange-continuous-model

# Retrain the shipped blocksworld planner (models/blocksworld: the atoms encoder, <= 30 blocks).
model-blocksworld: install
	OMP_NUM_THREADS=1 $(NP) train --task blocksworld --out $(OUT)/blocksworld
	OMP_NUM_THREADS=1 $(PY) bench/bench_stacking_planner.py --model $(OUT)/blocksworld \
		--parts quality,towers --out $(OUT)/blocksworld

clean:
	rm -rf $(OUT) .pytest_cache .ruff_cache .mypy_cache
