# gflab developer commands. `make install` sets up a fresh Debian 12 machine; `make test` runs the suite.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.gflab-installed

.PHONY: install test demo bench clean-venv

install: $(STAMP)

$(STAMP): pyproject.toml scripts/install_system.sh scripts/install_python.sh
	./scripts/install_system.sh
	./scripts/install_python.sh
	touch $(STAMP)

test: install
	OMP_NUM_THREADS=2 $(BIN)/python -m pytest tests

demo: install
	$(BIN)/gflab grasp samples/scene01

bench: install
	$(BIN)/gflab bench models

clean-venv:
	rm -rf $(VENV)
