# Two entry points for a fresh machine (see README): `make demo` and `make test`.
# Everything installs into a project venv (.venv), never into the system Python: Debian and Ubuntu refuse
# `pip install` there (PEP 668), and a venv keeps `aimbot` on the path of this checkout, not whatever is on PATH.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(PY) -m pip
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)

.PHONY: demo test test-all lint typecheck install install-sim system-deps venv bench golden clean-kernels \
	lerobot-venvs .venv-lerobot-v30 .venv-lerobot-v21 .venv-lerobot-v30-cues

# Debian packages: OSMesa for MuJoCo's headless rendering, venv support for the project venv, FFmpeg's libraries
# for torchcodec (LeRobot's video decoder, in the LeRobot venvs). Installed as root when missing.
system-deps:
	@missing=""; \
	ldconfig -p | grep -q libOSMesa || missing="$$missing libosmesa6"; \
	ldconfig -p | grep -q libavdevice || missing="$$missing ffmpeg"; \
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
# torch==2.13.0 first: that exact pin takes the CPU wheel; the extra's range alone could pull a CUDA build.
$(VENV)/.installed-all: pyproject.toml | $(PY)
	$(PIP) install -q "torch==2.13.0"
	$(PIP) install -q -e ".[all,realsense,dev,torch]"
	$(PIP) install -q --no-deps "openpi-client==0.1.2"
	$(PIP) install -q "datasets==3.6.0" "pandas<2.3"  # Hugging Face's reader, the independent check of LeRobot output
	touch $@ $(VENV)/.installed-sim

# LeRobot itself, one venv per version, to read the project's LeRobot outputs with LeRobot's own LeRobotDataset
# (tests/datasets/test_lerobot_own_reader.py): 0.4.x reads v3.0, 0.3.x reads v2.1 (what openpi loads). They pin
# torch < 2.11 and their own datasets/pandas/av, so they stay out of $(VENV). Pins: requirements/lerobot-*.txt.
# The torch stack (PyPI's CUDA wheels, a few GB; they run on CPU) is installed once, in .venv-lerobot-torch,
# which both LeRobot venvs see through a .pth file. Stamps make a rerun instant.
LEROBOT_PIP = PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(1)/bin/python -m pip install -q

.venv-lerobot-torch/.installed: requirements/lerobot-torch.txt | system-deps
	test -x .venv-lerobot-torch/bin/python || $(PYTHON) -m venv .venv-lerobot-torch
	$(call LEROBOT_PIP,.venv-lerobot-torch) -r $<
	touch $@

.venv-lerobot-%/.installed: requirements/lerobot-%.txt requirements/lerobot-torch.txt .venv-lerobot-torch/.installed
	test -x .venv-lerobot-$*/bin/python || $(PYTHON) -m venv .venv-lerobot-$*
	.venv-lerobot-torch/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])" \
		> "$$(.venv-lerobot-$*/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/lerobot-torch.pth"
	$(call LEROBOT_PIP,.venv-lerobot-$*) -r $<
	touch $@

.venv-lerobot-v30: .venv-lerobot-v30/.installed
.venv-lerobot-v21: .venv-lerobot-v21/.installed
lerobot-venvs: .venv-lerobot-v30 .venv-lerobot-v21

install-sim: system-deps $(VENV)/.installed-sim
install: system-deps $(VENV)/.installed-all lerobot-venvs

# scripts/train_lerobot_with_cues.py runs (tests/torch/test_lerobot_example.py) where LeRobot 0.4 does: its
# venv (.venv-lerobot-v30, LeRobot's own pins untouched) seen through a .pth, plus aimbot's runtime
# dependencies (numba ...) here; aimbot itself comes from src/ on PYTHONPATH.
.venv-lerobot-v30-cues/.installed: .venv-lerobot-v30/.installed
	test -x .venv-lerobot-v30-cues/bin/python || $(PYTHON) -m venv .venv-lerobot-v30-cues
	.venv-lerobot-v30/bin/python -c "import sys; print('\n'.join(p for p in sys.path if p.endswith('site-packages')))" \
		> "$$(.venv-lerobot-v30-cues/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/lerobot-v30.pth"
	PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 .venv-lerobot-v30-cues/bin/python -m pip install -q \
		"numba>=0.59" "pillow>=10" "tqdm>=4.60"
	touch $@
.venv-lerobot-v30-cues: .venv-lerobot-v30-cues/.installed
install: .venv-lerobot-v30-cues

demo: install-sim
	$(VENV)/bin/aimbot demo

lint: install
	$(PY) -m ruff check src tests benchmarks scripts
	$(PY) -m ruff format --check src tests benchmarks scripts

typecheck: install
	$(PY) -m mypy

# What CI runs: lint, type check, and every test except those marked slow.
test: install lint typecheck
	$(PY) -m pytest -m "not slow" -q

# Everything, the long simulator sweeps included.
test-all: install lint typecheck
	$(PY) -m pytest -q

bench: install
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_sim_wrapper.py
	$(PY) benchmarks/bench_robot_step.py
	$(PY) benchmarks/bench_dataset_pipeline.py
	$(PY) benchmarks/bench_torch.py
	$(PY) benchmarks/bench_torch_loader.py
	$(PY) benchmarks/bench_torch_gpu.py

# numba's on-disk cache checks only a kernel's own file: a kernel that inlines an edited helper from another
# module (render.py from draw.py, say) would run stale code. Clear it after editing kernels.
clean-kernels:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

golden: clean-kernels install
	$(PY) scripts/make_golden.py
