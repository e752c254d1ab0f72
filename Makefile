# Two commands for a newcomer on a fresh machine with Python 3.11:
#   make demo   - create .venv (pinned), run the main job on a built-in dataset, images in out/
#   make test   - create .venv if needed and run the tests
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): requirements.lock pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (this project needs Python 3.11; set PYTHON=...)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps -e .
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) blend/demo.py --out out

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m raycast_core bench

clean:
	rm -rf $(VENV) out dist .pytest_cache

# The extension zip (dist/virtual_ray_caster-<version>.zip), validated by Blender's validator.
# The real-GUI test (as root): Blender 4.3 + Xvfb in a Debian 13 chroot, see tools/ui/README.md.
.PHONY: extension test-ui

extension: $(STAMP)
	$(PY) tools/build_extension.py

test-ui: $(STAMP)
	bash tools/ui/run.sh
