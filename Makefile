# gflab developer commands. `make install` sets up a fresh Debian 12 machine; `make test` runs the suite.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.gflab-installed

.PHONY: install test test-fast notebook demo bench clean-venv

install: $(STAMP)

$(STAMP): pyproject.toml scripts/install_system.sh scripts/install_python.sh
	./scripts/install_system.sh
	./scripts/install_python.sh
	touch $(STAMP)

test: install
	OMP_NUM_THREADS=2 $(BIN)/python -m pytest tests

# the tests not marked slow or browser (a few minutes on 2 cores)
test-fast: install
	OMP_NUM_THREADS=2 $(BIN)/python -m pytest tests -m "not slow and not browser"

# the inspection notebook in JupyterLab on this machine only (--allow-root: containers run as root)
notebook: install
	$(BIN)/jupyter lab --ip 127.0.0.1 --no-browser --allow-root notebooks/inspect_scene.ipynb

demo: install
	$(BIN)/gflab grasp samples/scene01

bench: install
	$(BIN)/gflab bench models

clean-venv:
	rm -rf $(VENV)
