# Two entry points for a fresh machine (see README): `make demo` and `make test`.
# Everything installs into a project venv (.venv), never into the system Python: Debian and Ubuntu refuse
# `pip install` there (PEP 668), and a venv keeps `aimbot` on the path of this checkout, not whatever is on PATH.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(PY) -m pip
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

# LIBERO pins robosuite 1.4.0, mujoco 2.3.7 and numpy 1.26.4, which clash with the `sim` extra (robosuite 1.5):
# it gets its own venv, built from scratch by `make libero-venv` (the `libero` extra plus the test tools).
LIBERO_VENV ?= .venv-libero
LIBERO_PY := $(LIBERO_VENV)/bin/python
LIBERO_PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(LIBERO_PY) -m pip
# Selected in the LIBERO venv: LIBERO's own tests and the robosuite tests that hold on robosuite 1.4 and 1.5.
LIBERO_TESTS := tests/sim tests/datasets

.PHONY: demo test test-all test-libero lint typecheck install install-sim install-libero libero-venv system-deps \
	venv bench bench-libero golden clean-kernels

# Debian packages: OSMesa for MuJoCo's headless rendering, venv support for the project venv. Installed as root
# when missing.
system-deps:
	@missing=""; \
	ldconfig -p | grep -q libOSMesa || missing="$$missing libosmesa6"; \
	$(PYTHON) -c "import ensurepip, venv" 2>/dev/null || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then \
		if [ "$$(id -u)" = 0 ]; then \
			echo "installing Debian packages:$$missing"; \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
		else \
			echo "missing Debian packages:$$missing; run 'sudo apt-get install$$missing'" >&2; exit 1; \
		fi; \
	fi

$(PY): | system-deps
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip

venv: $(PY)

# Stamps: a second `make demo` / `make test` reinstalls only when pyproject.toml changed.
$(VENV)/.installed-sim: pyproject.toml | $(PY)
	$(PIP) install -q -e ".[sim]"
	touch $@

# openpi-client's metadata pins numpy<2; its code runs on the numpy we have, so it comes without its pins.
$(VENV)/.installed-all: pyproject.toml | $(PY)
	$(PIP) install -q -e ".[all,realsense,dev]"
	$(PIP) install -q --no-deps "openpi-client==0.1.2"
	$(PIP) install -q "datasets==3.6.0" "pandas<2.3"  # Hugging Face's reader, the independent check of LeRobot output
	touch $@ $(VENV)/.installed-sim

$(LIBERO_PY): | system-deps
	$(PYTHON) -m venv $(LIBERO_VENV)
	$(LIBERO_PIP) install -q --upgrade pip

$(LIBERO_VENV)/.installed: pyproject.toml | $(LIBERO_PY)
	$(LIBERO_PIP) install -q -e ".[libero,datasets,robot]" "pytest>=8" "pytest-timeout>=2" "hypothesis>=6.100"
	$(LIBERO_PIP) install -q --no-deps "openpi-client==0.1.2"  # openpi's own client for `aimbot libero-eval`
	touch $@

install-sim: system-deps $(VENV)/.installed-sim
install-libero libero-venv: system-deps $(LIBERO_VENV)/.installed
install: system-deps $(VENV)/.installed-all

demo: install-sim
	$(VENV)/bin/aimbot demo

lint: install
	$(PY) -m ruff check src tests benchmarks scripts
	$(PY) -m ruff format --check src tests benchmarks scripts

typecheck: install
	$(PY) -m mypy

# What CI runs: lint, type check, every test except those marked slow on robosuite 1.5, then the LIBERO tests
# and the version-agnostic robosuite tests on LIBERO's robosuite 1.4 (`test-libero`).
test: install lint typecheck
	$(PY) -m pytest -m "not slow and not libero" -q
	$(MAKE) test-libero

test-libero: install-libero
	$(LIBERO_PY) -m pytest $(LIBERO_TESTS) -m "(libero or sim_both) and not slow" -q -p no:cacheprovider \
		-W ignore::DeprecationWarning

# Everything, the long simulator sweeps included.
test-all: install lint typecheck install-libero
	$(PY) -m pytest -m "not libero" -q
	$(LIBERO_PY) -m pytest $(LIBERO_TESTS) -m "libero or sim_both" -q -p no:cacheprovider

bench: install
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_sim_wrapper.py
	$(PY) benchmarks/bench_robot_step.py
	$(PY) benchmarks/bench_dataset_pipeline.py

# LIBERO figures (its own venv): wrapper overhead on a real LIBERO step, regeneration frames/s, and the scripted
# expert's success rate over 20 benchmark initial states of two tasks (~15 min on 2 cores).
bench-libero: install-libero
	$(LIBERO_PY) benchmarks/bench_libero_step.py
	$(LIBERO_PY) benchmarks/bench_libero_expert.py --task libero_object:0 --task libero_object:5 --states 20

# numba's on-disk cache checks only a kernel's own file: a kernel that inlines an edited helper from another
# module (render.py from draw.py, say) would run stale code. Clear it after editing kernels.
clean-kernels:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

golden: clean-kernels install
	$(PY) scripts/make_golden.py
