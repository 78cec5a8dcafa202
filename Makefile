# The README's commands. Each target creates .venv and installs everything on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= config/scenario_s_shape.yaml
# The paper's S-shape on the right side (the goal config/scenario_s_shape.yaml aims at): u, v px, yaw deg.
GOAL ?= 726,450,112

# DDS must stay on loopback and off other people's domains (doc/design.md §6).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo scenario test test-fast stress lint venv clean bench

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	@# The browser tests drive Debian's chromium (doc/design.md §6): install it when missing and we can.
	@test -x /usr/bin/chromium || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get update -qq; apt-get install -y --no-install-recommends chromium; }; } || echo "no /usr/bin/chromium: browser tests skip (fail under CI)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install --no-deps -e .
	touch $@

# The node graph on the simulator (separate processes, Fast DDS on loopback). HEADLESS=1 exits 0
# once the arm has grown to shape, printing the summary and the run folder; otherwise Ctrl-C ends it.
demo: $(STAMP)
ifeq ($(HEADLESS),1)
	$(BIN)/origami_arm_vs_launch --profile sim --skip reference_tool --goal $(GOAL) --until-converged
else
	$(BIN)/origami_arm_vs_launch --profile sim --goal $(GOAL) --open-tool
endif

# The same core in one process, no ROS: a scenario file, metrics and paper-style plots.
scenario: $(STAMP)
	$(BIN)/origami_arm_vs_scenario $(SCENARIO)

# pytest exits 5 when it collects nothing; make treats any non-zero exit as failure.
test: $(STAMP)
	$(BIN)/python -m pytest

# The core tier: no ROS processes, no browser, nothing that takes seconds (under a minute on 2 cores).
test-fast: $(STAMP)
	$(BIN)/python -m pytest -m "not ros and not browser and not slow"

# The ROS-process tests N times in a row, stopping at the first failure: a test that fails one run
# in twenty fails a submission sooner or later. About 5 min a run on 2 cores.
N ?= 10
stress: $(STAMP)
	@for i in $$(seq 1 $(N)); do echo "== stress run $$i of $(N)"; \
	  $(BIN)/python -m pytest -q -m ros || { echo "stress: run $$i of $(N) failed"; exit 1; }; done; \
	  echo "stress: $(N) of $(N) runs passed"

lint: $(STAMP)
	$(BIN)/ruff check .

# Benchmarks (issue 7): ours vs baselines on random goals, obstacles, pipeline timings → doc/bench/
# (report.md, PNG figures, results.json) and the README's headline table. Prints numbers; ~5-6 min on 2 cores.
bench: $(STAMP)
	$(BIN)/python -m origami_arm_vs.evaluation.bench --out doc/bench --update-readme README.md

clean:
	rm -rf $(VENV) build install log runs
