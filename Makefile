# The README's commands. Each target creates .venv and installs everything on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The interface package origami_arm_vs_msgs, built into the venv (doc/messages.md).
MSGS_STAMP := $(VENV)/.msgs-built
MSGS_SRC   := $(wildcard msg_defs/msg/*.msg) msg_defs/CMakeLists.txt msg_defs/package.xml msg_defs/build_in_venv.py
SCENARIO ?= config/scenario_s_shape.yaml
# MODULES=N: an arm of N modules for demo (origami_arm_vs_launch --modules N); the simulated rig's
# per-module errors for it come from config/sim_modules_N.yaml when there is one, the goal from GOAL_N.
MODULES ?=
# Goals (u, v px, yaw deg). 2 modules: the paper's S-shape on the right (config/scenario_s_shape.yaml's).
GOAL_2 := 726,450,112
# 3 modules: an S with a hook, [[120, -0.5], [130, 0.8], [110, -0.6]] (mm, rad per module) in view.
GOAL_3 := 702,531,72
GOAL ?= $(or $(GOAL_$(or $(MODULES),2)),$(GOAL_2))
MODULE_ARGS := $(if $(MODULES),--modules $(MODULES) $(addprefix --params ,$(wildcard config/sim_modules_$(MODULES).yaml)))

# DDS must stay on loopback and off other people's domains (doc/design.md §6).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo scenario test test-fast stress soak lint venv clean bench bench-scenario

venv: $(MSGS_STAMP)

$(STAMP): requirements.txt setup.py package.xml
	@# The browser tests drive Debian's chromium (doc/design.md §6): install it when missing and we can.
	@test -x /usr/bin/chromium || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { apt-get update -qq; apt-get install -y --no-install-recommends chromium; }; } || echo "no /usr/bin/chromium: browser tests skip (fail under CI)"
	@# The message package's type supports are C and C++ (doc/messages.md): the compilers, make, cmake.
	@command -v gcc >/dev/null && command -v g++ >/dev/null && command -v make >/dev/null && command -v cmake >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	    { apt-get update -qq; apt-get install -y --no-install-recommends gcc g++ make cmake; }; } || \
	  echo "gcc, g++, make or cmake missing and not root: install them, then run make venv again"
	@# A Debian Python keeps Python.h in python3-dev; a python.org or pyenv build has it already.
	@$(PYTHON) -c "import sysconfig, os, sys; sys.exit(not os.path.isfile(os.path.join(sysconfig.get_paths()['include'], 'Python.h')))" || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	    { apt-get update -qq; apt-get install -y --no-install-recommends python3-dev; }; } || \
	  echo "no Python.h for $(PYTHON) and not root: install its headers (python3-dev), then run make venv again"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install --no-deps -e .
	touch $@

# Rebuilt when a definition or the build changes; a re-run with nothing changed does nothing.
$(MSGS_STAMP): $(STAMP) $(MSGS_SRC)
	$(BIN)/python msg_defs/build_in_venv.py --build-base build/origami_arm_vs_msgs
	touch $@

# The node graph on the simulator (separate processes, Fast DDS on loopback). HEADLESS=1 exits 0
# once the arm has grown to shape, printing the summary and the run folder; otherwise Ctrl-C ends it.
demo: $(MSGS_STAMP)
ifeq ($(HEADLESS),1)
	$(BIN)/origami_arm_vs_launch --profile sim $(MODULE_ARGS) --skip reference_tool --goal $(GOAL) --until-converged
else
	$(BIN)/origami_arm_vs_launch --profile sim $(MODULE_ARGS) --goal $(GOAL) --open-tool
endif

# The same core in one process, no ROS: a scenario file, metrics and paper-style plots.
scenario: $(MSGS_STAMP)
	$(BIN)/origami_arm_vs_scenario $(SCENARIO)

# pytest exits 5 when it collects nothing; make treats any non-zero exit as failure.
test: $(MSGS_STAMP)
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

# The fault soak (issue 13): four graphs side by side (three sim, one hil with the board emulator) for
# about 9.5 min of wall time, random goals, faults while the arm grows (occlusions, dropped and frozen
# frames, stamp jumps, killed nodes, a killed board, garbage on every input) -> doc/soak/report.md and
# soak.json; exit 0 only if every invariant held.
SOAK_ARGS ?=
soak: $(MSGS_STAMP)
	$(BIN)/python -m origami_arm_vs.evaluation.soak_run --out doc/soak $(SOAK_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check .

# The headline (issue 12): ours, (a) frozen J and (b) the whole-body direct servo on 50 rigs of the
# randomized family at x1, x1.5, x2, judged as the user sees them, with obstacle corridors, and on
# 20 rigs of 3 modules at x1 (--modules-goals 0 skips them), with the pipeline's speeds and the IK's
# and the loop's cost against N = 2..5 -> doc/bench/headline.json, headline_results.json,
# headline.md, figures, and the README's headline table (built from headline.json). One line per
# run. 4.0 min on 2 idle cores (2026-12-21);
# a quick run: make bench BENCH_ARGS="--goals 6 --corridors 6 --mirror-rigs 0 --modules-goals 2".
BENCH_ARGS ?=
bench: $(STAMP)
	$(BIN)/python -m origami_arm_vs.evaluation.headline --out doc/bench --update-readme README.md $(BENCH_ARGS)

# The paper's experiments on the fixed acceptance scenario (issue 7): feature metrics, the old
# baselines, obstacle corridors and the pipeline's speed (the node graph needs ROS) ->
# doc/bench/report.md, results.json and its figures. Leaves the README's table alone.
bench-scenario: $(MSGS_STAMP)
	$(BIN)/python -m origami_arm_vs.evaluation.bench --out doc/bench

clean:
	rm -rf $(VENV) build install log runs
