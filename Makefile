# Two entry points for a fresh machine (see README): `make demo` and `make test`.
PYTHON ?= python3
PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(PYTHON) -m pip
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: demo test test-all lint typecheck install install-sim system-deps bench golden clean-kernels

# Debian packages: OSMesa for MuJoCo's headless rendering. Installed as root when missing.
system-deps:
	@if ! ldconfig -p | grep -q libOSMesa; then \
		if [ "$$(id -u)" = 0 ]; then \
			apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6 >/dev/null; \
		else \
			echo "MuJoCo needs OSMesa for headless rendering: run 'sudo apt-get install libosmesa6'" >&2; exit 1; \
		fi; \
	fi

install-sim: system-deps
	$(PIP) install -q -e ".[sim]"

# openpi-client's metadata pins numpy<2; its code runs on the numpy we have, so it comes without its pins.
install: system-deps
	$(PIP) install -q -e ".[all,realsense,dev]"
	$(PIP) install -q --no-deps "openpi-client==0.1.2"
	$(PIP) install -q "datasets==3.6.0" "pandas<2.3"  # Hugging Face's reader, the independent check of LeRobot output

demo: install-sim
	aimbot demo

lint:
	$(PYTHON) -m ruff check src tests benchmarks scripts
	$(PYTHON) -m ruff format --check src tests benchmarks scripts

typecheck:
	$(PYTHON) -m mypy

# What CI runs: lint, type check, and every test except those marked slow.
test: install lint typecheck
	$(PYTHON) -m pytest -m "not slow" -q

# Everything, the long simulator sweeps included.
test-all: install lint typecheck
	$(PYTHON) -m pytest -q

bench: install
	$(PYTHON) benchmarks/bench_core.py
	$(PYTHON) benchmarks/bench_sim_wrapper.py
	$(PYTHON) benchmarks/bench_robot_step.py
	$(PYTHON) benchmarks/bench_dataset_pipeline.py

# numba's on-disk cache checks only a kernel's own file: a kernel that inlines an edited helper from another
# module (render.py from draw.py, say) would run stale code. Clear it after editing kernels.
clean-kernels:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

golden: clean-kernels
	$(PYTHON) scripts/make_golden.py
