# The two commands of the README's set-up. On a fresh machine each does its own set-up, idempotently:
#   make train   PPO on the embedded default world (python -m drone_nav.train $(ARGS))
#   make test    the test suite (python -m pytest -q $(ARGS))
# Set-up: the headless GL packages (apt-get, only where it exists and we are root, only if missing),
# then .venv with the CPU torch wheel installed first and pinned, then this package (editable, with its
# dev, export and ray extras). .venv is rebuilt only when pyproject.toml is newer than its stamp.
# Options: ARGS="..." is passed on (make train ARGS="--stop-after 1"), PYTHON=python3.11 picks the interpreter.

PYTHON ?= python3
ARGS ?=
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.drone_nav-installed
TORCH_PIN := torch==2.13.0
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6

export MUJOCO_GL := egl
export PYOPENGL_PLATFORM := egl

.PHONY: train test setup gl

train: setup
	$(PY) -m drone_nav.train $(ARGS)

test: setup
	$(PY) -m pytest -q $(ARGS)

setup: gl $(STAMP)

gl:
	@if command -v dpkg >/dev/null 2>&1 && dpkg -s $(GL_PACKAGES) >/dev/null 2>&1; then \
	  echo "make: headless GL packages present ($(GL_PACKAGES))"; \
	elif command -v apt-get >/dev/null 2>&1 && [ "$$(id -u)" = 0 ]; then \
	  echo "make: installing the headless GL packages for offscreen rendering: apt-get install -y $(GL_PACKAGES)"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(GL_PACKAGES) >/dev/null) \
	    || echo "make: warning: could not install them; videos will not render and the rendering tests will skip"; \
	else \
	  echo "make: cannot install the headless GL packages here (needs apt-get as root): install $(GL_PACKAGES)" \
	       "(or your system's EGL/OSMesa) for videos; without them the rendering tests skip"; \
	fi

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
	  || { echo "make: $(PYTHON) is older than Python 3.11; give PYTHON=python3.11"; exit 1; }
	@if [ ! -x $(PY) ]; then echo "make: creating the virtual environment $(VENV) ($(PYTHON) -m venv)"; \
	  $(PYTHON) -m venv $(VENV); fi
	@echo "make: installing $(TORCH_PIN) (CPU) first, so that nothing pulls a CUDA build"
	$(PY) -m pip install -q $(TORCH_PIN)
	@echo "$(TORCH_PIN)" > $(VENV)/constraints.txt
	@echo "make: installing drone_nav (editable) with its dev, export and ray extras into $(VENV)"
	$(PY) -m pip install -q -c $(VENV)/constraints.txt -e ".[dev,export,ray]"
	@touch $(STAMP)
	@echo "make: $(VENV) is ready"
