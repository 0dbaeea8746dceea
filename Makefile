# Two entry points for a fresh machine (see README): `make demo` and `make test`.
# Everything installs into a project venv (.venv), never into the system Python: Debian and Ubuntu refuse
# `pip install` there (PEP 668), and a venv keeps `aimbot` on the path of this checkout, not whatever is on PATH.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(PY) -m pip
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= $(MUJOCO_GL)
# Ray on loopback only (tests and benchmarks start Ray; 0 keeps `ray start` and ray.init on 127.0.0.1).
export RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER := 0

# LIBERO pins robosuite 1.4.0, mujoco 2.3.7 and numpy 1.26.4, which clash with the `sim` extra (robosuite 1.5):
# it gets its own venv, built from scratch by `make libero-venv` (the `libero` extra plus the test tools).
LIBERO_VENV ?= .venv-libero
LIBERO_PY := $(LIBERO_VENV)/bin/python
LIBERO_PIP := PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(LIBERO_PY) -m pip
# Selected in the LIBERO venv: LIBERO's own tests and the robosuite tests that hold on robosuite 1.4 and 1.5.
LIBERO_TESTS := tests/sim tests/datasets/test_regenerate_libero.py

.PHONY: demo test test-all test-libero lint typecheck install install-sim install-libero libero-venv system-deps \
	venv bench bench-libero policy-experiment golden pictures clean-kernels lerobot-venvs .venv-lerobot-v30 .venv-lerobot-v21 \
	.venv-lerobot-v30-cues .venv-lerobot-v07 .venv-py312 test-py312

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
	$(PIP) install -q -e ".[all,realsense,dev,torch,bench]"
	$(PIP) install -q --no-deps "openpi-client==0.1.2"
	$(PIP) install -q "datasets==3.6.0" "pandas<2.3"  # Hugging Face's reader, the independent check of LeRobot output
	# pinocchio (extra urdf) with the numpy the rest resolved: pin >= 3 would pull numpy 2 under the other pins
	$(PIP) install -q -e ".[urdf]" "numpy==$$($(PY) -c 'import numpy; print(numpy.__version__)')"
	touch $@ $(VENV)/.installed-sim

$(LIBERO_PY): | system-deps
	$(PYTHON) -m venv $(LIBERO_VENV)
	$(LIBERO_PIP) install -q --upgrade pip

$(LIBERO_VENV)/.installed: pyproject.toml | $(LIBERO_PY)
	$(LIBERO_PIP) install -q -e ".[libero,datasets,robot]" "pytest>=8" "pytest-timeout>=2" "hypothesis>=6.100"
	$(LIBERO_PIP) install -q --no-deps "openpi-client==0.1.2"  # openpi's own client for `aimbot libero-eval`
	touch $@

# LeRobot itself, one venv per version, to read the project's LeRobot outputs with LeRobot's own LeRobotDataset
# (tests/datasets/test_lerobot_own_reader.py): 0.4.x reads v3.0, 0.3.x reads v2.1 (what openpi loads). They pin
# torch < 2.11 and their own datasets/pandas/av, so they stay out of $(VENV). Pins: requirements/lerobot-*.txt.
# The torch stack (PyPI's CUDA wheels, a few GB; they run on CPU) is installed once, in the lerobot-torch venv,
# which both LeRobot venvs see through a .pth file.
# These tool venvs are large and fully pinned, so they are built once per set of pins in $(TOOL_VENVS), outside
# the checkout (every clone on the machine shares them; a new pin gives a new folder), and linked into the
# checkout as .venv-lerobot-v30 / .venv-lerobot-v21, where the tests look for them.
TOOL_VENVS ?= $(HOME)/.cache/aimbot/venvs
pins_of = $(shell cat $(1) | $(PYTHON) -c "import hashlib, sys; print(hashlib.sha256(sys.stdin.buffer.read()).hexdigest()[:12])")
LEROBOT_TORCH_VENV := $(TOOL_VENVS)/lerobot-torch-$(call pins_of,requirements/lerobot-torch.txt)
LEROBOT_V30_VENV := $(TOOL_VENVS)/lerobot-v30-$(call pins_of,requirements/lerobot-v30.txt requirements/lerobot-torch.txt)
LEROBOT_V21_VENV := $(TOOL_VENVS)/lerobot-v21-$(call pins_of,requirements/lerobot-v21.txt requirements/lerobot-torch.txt)
LEROBOT_PIP = PIP_ROOT_USER_ACTION=ignore PIP_DISABLE_PIP_VERSION_CHECK=1 $(1)/bin/python -m pip install -q

# No prerequisite on the requirement files: their content is in the folder's name (a fresh clone's new mtimes
# must not rebuild). A folder without its stamp is a build that was cut short: it is made again from scratch.
$(LEROBOT_TORCH_VENV)/.installed: | system-deps
	rm -rf $(@D) && $(PYTHON) -m venv $(@D)
	$(call LEROBOT_PIP,$(@D)) -r requirements/lerobot-torch.txt
	touch $@

$(TOOL_VENVS)/lerobot-%/.installed: | $(LEROBOT_TORCH_VENV)/.installed
	rm -rf $(@D) && $(PYTHON) -m venv $(@D)
	$(LEROBOT_TORCH_VENV)/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])" \
		> "$$($(@D)/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/lerobot-torch.pth"
	$(call LEROBOT_PIP,$(@D)) -r requirements/lerobot-$(firstword $(subst -, ,$*)).txt
	touch $@

.venv-lerobot-v30: $(LEROBOT_V30_VENV)/.installed
	ln -sfn $(LEROBOT_V30_VENV) $@
.venv-lerobot-v21: $(LEROBOT_V21_VENV)/.installed
	ln -sfn $(LEROBOT_V21_VENV) $@
lerobot-venvs: .venv-lerobot-v30 .venv-lerobot-v21

# Today's LeRobot (0.7.x, requirements/lerobot-v07.txt) needs Python >= 3.12, so it cannot share the 3.11 torch
# venv above: its own torch (2.11, the smallest wheel LeRobot admits) goes in with it. Built and cached the same
# way, from a python3.12 found on the machine: the system's, else pyenv's (this machine image has pyenv's 3.12.1,
# whose shim on PATH refuses to run while pyenv's global version is another one).
PYTHON312 ?= $(firstword $(wildcard /usr/bin/python3.12 /usr/local/bin/python3.12 $(HOME)/.pyenv/versions/3.12*/bin/python3.12) python3.12)
LEROBOT_V07_VENV := $(TOOL_VENVS)/lerobot-v07-$(call pins_of,requirements/lerobot-v07.txt)
$(LEROBOT_V07_VENV)/.installed: | system-deps
	rm -rf $(@D) && $(PYTHON312) -m venv $(@D)
	$(call LEROBOT_PIP,$(@D)) -r requirements/lerobot-v07.txt
	touch $@
.venv-lerobot-v07: $(LEROBOT_V07_VENV)/.installed
	ln -sfn $(LEROBOT_V07_VENV) $@
lerobot-venvs: .venv-lerobot-v07

install-sim: system-deps $(VENV)/.installed-sim
install-libero libero-venv: system-deps $(LIBERO_VENV)/.installed
install: system-deps $(VENV)/.installed-all lerobot-venvs

# scripts/train_lerobot_with_cues.py runs (tests/torch/test_lerobot_example.py) where LeRobot 0.4 does: its
# venv (LeRobot's own pins untouched) seen through a .pth, plus aimbot's runtime dependencies (numba ...) here;
# aimbot itself comes from src/ on PYTHONPATH. Cached beside the LeRobot venv it extends.
LEROBOT_V30_CUES_VENV := $(LEROBOT_V30_VENV)-cues
$(LEROBOT_V30_CUES_VENV)/.installed: | $(LEROBOT_V30_VENV)/.installed
	rm -rf $(@D) && $(PYTHON) -m venv $(@D)
	$(LEROBOT_V30_VENV)/bin/python -c "import sys; print('\n'.join(p for p in sys.path if p.endswith('site-packages')))" \
		> "$$($(@D)/bin/python -c "import sysconfig; print(sysconfig.get_paths()['purelib'])")/lerobot-v30.pth"
	$(call LEROBOT_PIP,$(@D)) "numba>=0.59" "pillow>=10" "tqdm>=4.60"
	touch $@
.venv-lerobot-v30-cues: $(LEROBOT_V30_CUES_VENV)/.installed
	ln -sfn $(LEROBOT_V30_CUES_VENV) $@
install: .venv-lerobot-v30-cues

# The package on Python 3.12 too (LeRobot 0.7 needs >= 3.12, so users who train with it run aimbot there):
# a venv with the dependencies of the core, datasets and robot extras and the test tools (aimbot itself runs from
# src/ on PYTHONPATH), cached like the tool venvs above by the hash of pyproject.toml and linked as .venv-py312;
# it runs a representative core + datasets subset of the tests (`make test-py312`, part of `make test`).
PY312_VENV := $(TOOL_VENVS)/py312-$(call pins_of,pyproject.toml)
PY312_TESTS := tests/test_render.py tests/test_trace.py tests/test_geometry.py tests/test_golden.py tests/test_noise.py \
	tests/test_camera.py tests/datasets/test_spec.py tests/datasets/test_joints_spec.py tests/datasets/test_lerobot.py \
	tests/datasets/test_hdf5.py tests/datasets/test_video.py tests/robot/test_kinematics.py
$(PY312_VENV)/.installed: | system-deps
	rm -rf $(@D) && $(PYTHON312) -m venv $(@D)
	$(call LEROBOT_PIP,$(@D)) ".[datasets,robot,dev]"
	$(@D)/bin/python -m pip uninstall -q -y aimbot  # its dependencies stay; the tests import this checkout's src/
	rm -rf build
	touch $@
.venv-py312: $(PY312_VENV)/.installed
	ln -sfn $(PY312_VENV) $@
install: .venv-py312

# Hugging Face's `datasets` reader is not in the 3.12 venv (it runs in .venv), and with tests/ on sys.path
# `import datasets` would find tests/datasets instead: that reader's check runs in .venv only.
PY312_KNOWN := --deselect "tests/datasets/test_lerobot.py::test_hugging_face_datasets_loads_v21_like_lerobot"
# AIMBOT_TEST_WARMUP=0: compile only the kernels this subset calls (tests/conftest.py), not all of them.
test-py312: .venv-py312
	AIMBOT_TEST_WARMUP=0 PYTHONPATH=$(CURDIR)/src .venv-py312/bin/python -m pytest $(PY312_TESTS) $(PY312_KNOWN) -m "not slow" -q \
		-p no:cacheprovider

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
	$(PY) -m pytest -m "not slow and not libero" -q --durations=25
	$(MAKE) test-libero
	$(MAKE) test-py312

test-libero: install-libero
	$(LIBERO_PY) -m pytest $(LIBERO_TESTS) -m "(libero or sim_both) and not slow" -q -p no:cacheprovider --durations=15 \
		-W ignore::DeprecationWarning --timeout=1200

# Everything, the long simulator sweeps included.
test-all: install lint typecheck install-libero
	$(PY) -m pytest -m "not libero" -q
	$(LIBERO_PY) -m pytest $(LIBERO_TESTS) -m "libero or sim_both" -q -p no:cacheprovider

bench: install
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_extra_cues.py
	$(PY) benchmarks/bench_raw_arrays.py
	$(PY) benchmarks/bench_calibration.py
	$(PY) benchmarks/bench_sim_wrapper.py
	$(PY) benchmarks/bench_robot_step.py
	$(PY) benchmarks/bench_dataset_pipeline.py
	$(PY) benchmarks/bench_ray_job.py
	$(PY) benchmarks/bench_torch.py
	$(PY) benchmarks/bench_torch_loader.py
	$(PY) benchmarks/bench_torch_gpu.py
	$(PY) benchmarks/bench_view.py

# The learned-policy experiment (benchmarks/policy/README.md): Stack-place, image-only chunked BC, plain vs AimBot vs
# misaligned vs single-view cues, 10 paired seeds each, plus the cue-readability probe; hours on 2 cores, resumable
# by cell (a rerun continues from benchmarks/policy/results/cells). Writes results/, plot.png, loss.png, the READMEs.
policy-experiment: install
	MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa nice -n 15 $(PY) benchmarks/policy/run.py

# LIBERO figures (its own venv): wrapper overhead on a real LIBERO step, regeneration frames/s, the scripted
# expert's success rate over 20 benchmark initial states of two tasks (~15 min on 2 cores), and where the
# official_libero* presets draw against the official renderer on 84 frames (~12 min once, then cached: 1 min).
bench-libero: install-libero
	$(LIBERO_PY) benchmarks/bench_libero_step.py
	$(LIBERO_PY) benchmarks/bench_official_agreement.py
	$(LIBERO_PY) benchmarks/bench_libero_expert.py --task libero_object:0 --task libero_object:5 --states 20

# Drop numba's on-disk cache (to time a cold start, say). Editing kernels needs no such step: every kernel's cache is
# keyed on all the files that define kernels (aimbot.kernels.KERNEL_MODULES), so an edit of any of them recompiles.
clean-kernels:
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete

golden: install
	$(PY) scripts/make_golden.py

# The README/docs pictures from robosuite and LIBERO (scripts/make_doc_pictures.py): the viewer screenshot needs
# Debian's xvfb and xauth (a virtual screen for rerun's own screenshot), installed here as root when missing.
pictures: install install-libero
	@command -v xvfb-run >/dev/null || { [ "$$(id -u)" = 0 ] && apt-get update -qq && apt-get install -y -qq xvfb xauth >/dev/null; } \
		|| { echo "missing Debian packages: xvfb xauth" >&2; exit 1; }
	$(PY) scripts/make_doc_pictures.py
	$(LIBERO_PY) scripts/make_doc_pictures.py libero
