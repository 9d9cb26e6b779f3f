# The two set-up commands: `make test` and `make factory`. Each creates .venv if missing and installs everything.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
PYTHON ?= python3.11
PRESET ?= local
STORE  ?= .factory/store

export OMP_NUM_THREADS ?= 1
export PREFECT_SERVER_ANALYTICS_ENABLED := false
export HF_HUB_OFFLINE := 1

.PHONY: test factory bench-results seed-store install lint clean

install: $(STAMP)

# The planner's LeRobot plugin (plugins/lerobot_policy_opt2vla) is installed without dependencies: they are the
# project's own, installed by the line before it.
$(STAMP): pyproject.toml requirements.lock deploy/install-system-deps.sh plugins/lerobot_policy_opt2vla/pyproject.toml
	bash deploy/install-system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c requirements.lock -e '.[test]'
	$(PY) -m pip install -q --no-deps -e plugins/lerobot_policy_opt2vla
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

factory: seed-store
	$(VENV)/bin/opt2vla factory --preset $(PRESET) --store $(STORE)

# The preset's committed controllers (results/controllers/PRESET/) and VLA planners (results/vla-policies/PRESET/),
# as `opt2vla artifacts fetch` writes them, put into the store under their own digests: while the code they were
# trained with is unchanged, their stage finds them instead of training again; after a change their digest no longer
# matches and the stage trains anew.
COMMITTED := $(wildcard results/controllers/$(PRESET)/*/manifest.json results/vla-policies/$(PRESET)/*/manifest.json)
seed-store: $(STAMP)
ifneq ($(COMMITTED),)
	$(VENV)/bin/opt2vla artifacts put $(dir $(COMMITTED)) --store $(STORE)
endif

# The bench preset's controllers and their Table I (hours on 2 cores; cached stage by stage, so it resumes).
bench-results: $(STAMP)
	$(MAKE) seed-store PRESET=bench
	$(VENV)/bin/opt2vla stage to --preset bench --store $(STORE)
	$(VENV)/bin/opt2vla stage fct --preset bench --store $(STORE)
	$(VENV)/bin/opt2vla eval forces --preset bench --store $(STORE) --out results

lint: $(STAMP)
	$(VENV)/bin/ruff check opt2vla schemas storage tasks flows cli tests plugins

clean:
	rm -rf .factory .pytest_cache
