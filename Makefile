# Quick start: `make demo` and `make test`. Both create (or reuse) .venv and
# install the package with its dependencies into it, from scratch if needed.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
HDC := $(VENV)/bin/hdc-pin
STAMP := $(VENV)/.hdc-pin-installed
OUT ?= out

.PHONY: demo test bench install clean

install: $(STAMP)

$(STAMP): pyproject.toml setup.py hdc_pin/rollout/compiled_rk4.cpp
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	HDC_PIN_REQUIRE_EXTENSION=1 $(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(HDC) plan scenarios/paper_planar3.toml --out $(OUT)/plan.json
	$(HDC) verify $(OUT)/plan.json --max-attitude-deviation 1e-8 --max-position-error 0.001 > $(OUT)/verify.json
	@echo "verify: $$($(PY) -c 'import json,sys; r=json.load(open(sys.argv[1])); print("attitude deviation %.3g rad, end-effector error %.3g m, joint-limit margin %.3f rad" % (r["attitude_deviation_max"], r["end_effector_error_to_goal"], r["joint_limit_margin"]))' $(OUT)/verify.json)"
	$(HDC) replay $(OUT)/plan.json --html $(OUT)/replay.html
	$(HDC) figures $(OUT)/plan.json --out-dir $(OUT)/figures
	@echo "demo outputs: $(OUT)/plan.json $(OUT)/verify.json $(OUT)/replay.html $(OUT)/figures/"

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m pip install --quiet -e '.[test,bench]'
	$(HDC) bench rollout
	$(HDC) bench planner
	$(HDC) bench reach

clean:
	rm -rf $(OUT) .pytest_cache build *.egg-info
