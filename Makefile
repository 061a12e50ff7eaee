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

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(HDC) simulate scenarios/paper_planar3.toml --segments "1:1.2,-2:0.9,3:1.5,-1:0.6,2:1.0" --out $(OUT)/simulated.json
	$(HDC) verify $(OUT)/simulated.json --max-attitude-deviation 1e-8
	@echo "demo outputs: $(OUT)/simulated.json"

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(HDC) bench rollout

clean:
	rm -rf $(OUT) .pytest_cache build *.egg-info
