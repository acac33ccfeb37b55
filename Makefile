# Two commands do all set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
# The local CPU wheel; on a Jetson or a CUDA machine use: make TORCH_SPEC=torch ...
TORCH_SPEC ?= torch==2.13.0
STAMP  := $(VENV)/.sogmp-installed
# DDS timing on a loaded 2-core machine was seen to fail one test in ~3 runs: rerun a failure once,
# visibly (the summary lists every rerun), so that a real failure still fails.
PYTEST_ARGS ?= --reruns 1 --reruns-delay 2 -r fER

.PHONY: venv test demo bench clean

$(STAMP): setup.py requirements-dev.txt
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --upgrade pip
	$(VPY) -m pip install -q "$(TORCH_SPEC)"
	$(VPY) -m pip install -q -r requirements-dev.txt
	$(VPY) -m pip install -q --no-deps -e .
	@touch $(STAMP)

venv: $(STAMP)

test: venv
	$(VPY) -m pytest -q $(PYTEST_ARGS) test

demo: venv
	$(VENV)/bin/sogmp demo --out out/demo

bench: venv
	$(VENV)/bin/sogmp bench --out docs

clean:
	rm -rf build install log out .pytest_cache
