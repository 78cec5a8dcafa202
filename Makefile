# The README's commands. Each target creates .venv and installs everything on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
SCENARIO ?= config/scenario_s_shape.yaml

# DDS must stay on loopback and off other people's domains (DESIGN §6).
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: demo test venv clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -r requirements.txt
	$(BIN)/python -m pip install --no-deps -e .
	touch $@

demo: $(STAMP)
	$(BIN)/origami_arm_vs_scenario $(SCENARIO)

# pytest exits 5 when it collects nothing; make treats any non-zero exit as failure.
test: $(STAMP)
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV) build install log runs
