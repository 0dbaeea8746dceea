"""aimbot.kernels: the uncompiled twins draw the compiled kernels' pixels, a cold cache draws at once and says so
once, aimbot.warmup() leaves nothing to compile, and the kernels module depends on no other aimbot module."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np

import aimbot
from aimbot import PRESETS, synthetic
from aimbot.kernels import _KERNELS, BACKGROUND_NOTICE, COMPILE_SECONDS, KERNEL_MODULES, MACHINE_LOCK, MODE_VARIABLE

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from make_golden import CUE_NAMES, GOLDEN_SIZE, cue_panel, preset_panel  # noqa: E402


def panels() -> dict[str, np.ndarray]:
    """Every preset's golden panel (fixed and wrist views, open and closed), every extra cue's, the batch path
    (both kinds, a moving camera, a strided depth stack), the cue layers (one view, a batch, DrawCues' layer
    canvas), the float-image route of aimbot.torch, ViewDrawer's compiled call and the traces."""
    out = {f"preset/{name}": preset_panel(name, *GOLDEN_SIZE) for name in PRESETS}
    out.update({f"cues/{name}": cue_panel(name, *GOLDEN_SIZE) for name in CUE_NAMES})
    scene = synthetic.Scene()
    width, height = GOLDEN_SIZE
    poses = [synthetic.gripper_pose(is_open=bool(i % 2), gripper_width_m=0.04 + 0.01 * i) for i in range(3)]
    ee = aimbot.EndEffector.from_rotation_matrix(
        np.stack([p.position for p in poses]), np.stack([p.rotation for p in poses]), np.array([True, False, True]),
        gripper_width_m=np.array([0.08, 0.04, 0.06]),
    )  # fmt: skip
    fixed = synthetic.fixed_camera(width, height)
    rgb, depth = scene.render(fixed)
    wrists = [synthetic.wrist_camera(p, width, height) for p in poses]
    moving = aimbot.Camera(wrists[0].K, np.stack([c.cam_from_world for c in wrists]), width, height)
    views = [scene.render(c) for c in wrists]
    wrist_rgb, wrist_depth = np.stack([v[0] for v in views]), np.stack([v[1] for v in views])
    for name in ("default", "grasp_sense", "official_libero"):
        stack = np.stack([rgb] * 3)
        static_depth = np.broadcast_to(depth, (3, *depth.shape))
        out[f"batch/fixed/{name}"] = aimbot.render_batch(stack, static_depth, fixed, ee, kind="fixed", style=name)
        out[f"batch/wrist/{name}"] = aimbot.render_batch(wrist_rgb, wrist_depth, moving, ee, kind="wrist", style=name)
        out[f"layers/fixed/{name}"] = aimbot.cue_layer_batch(static_depth, fixed, ee, kind="fixed", style=name)
        out[f"layers/wrist/{name}"] = aimbot.cue_layer_batch(wrist_depth, moving, ee, kind="wrist", style=name)
    from aimbot.render import render_view

    for kind, (image, depth_map, camera) in (("fixed", (rgb, depth, fixed)), ("wrist", (*views[0], wrists[0]))):
        canvas = np.ascontiguousarray((image / 255.0).astype(np.float32).transpose(2, 0, 1)).transpose(1, 2, 0)
        render_view(kind, canvas, depth_map, camera, ee.frame(0), PRESETS["default"], None, traced=False,
                  float_canvas=True)  # fmt: skip
        out[f"float/{kind}"] = canvas
        out[f"layer/{kind}"] = aimbot.cue_layer(depth_map, camera, ee.frame(0), kind=kind, style="default+axes")
        layer_canvas = np.zeros((4, height, width), np.float32).transpose(1, 2, 0)  # DrawCues(output="layer")
        render_view(kind, layer_canvas, depth_map, camera, ee.frame(0), PRESETS["default"], None, traced=False,
                    float_canvas=True)  # fmt: skip
        out[f"layer_canvas/{kind}"] = layer_canvas
        first = ee.frame(0)
        out[f"stream/{kind}"] = aimbot.ViewDrawer(kind=kind, quat_order=first.quat_order).draw(
            np.array(image), np.array(depth_map, dtype=np.float32), np.array(camera.K), np.array(camera.cam_from_world),
            np.array(first.position), np.array(first.quat), bool(first.is_open),
        )  # fmt: skip
        traced = aimbot.trace(depth_map, camera, ee.frame(0), kind=kind)
        out[f"trace/{kind}"] = np.concatenate([traced.ray, traced.visible, [traced.last_visible]])
    batch = aimbot.trace_batch(wrist_depth, moving, ee, kind="wrist")
    out["trace_batch"] = np.concatenate([batch.start_uv.ravel(), batch.visible.ravel(), batch.num_points])
    return out


def compiled_signatures() -> int:
    return sum(len(k.signatures) for k in _KERNELS)


def run_python(code: str, **env: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT / "tests")]), **env},
        capture_output=True, text=True, timeout=600, cwd=ROOT,
    )  # fmt: skip


def test_twins_draw_the_pixels_of_the_compiled_kernels(tmp_path):
    """Every golden scene, the batch path and the float route in a process that runs only twins (4 threads at
    once for the default panel): byte for byte the compiled images, and nothing compiled there."""
    code = f"""
import threading, numpy as np, test_kernels as t
images = t.panels()
threaded = [None] * 4
def draw(i):
    threaded[i] = t.preset_panel("default", *t.GOLDEN_SIZE)
threads = [threading.Thread(target=draw, args=(i,)) for i in range(4)]
[thread.start() for thread in threads]
[thread.join() for thread in threads]
images.update({{f"thread/{{i}}": image for i, image in enumerate(threaded)}})
images["compiled"] = np.array(t.compiled_signatures())
np.savez({str(tmp_path / "twins.npz")!r}, **images)
"""
    result = run_python(code, **{MODE_VARIABLE: "python"})
    assert result.returncode == 0, result.stderr
    twins = dict(np.load(tmp_path / "twins.npz"))
    assert twins.pop("compiled") == 0
    compiled = panels()
    for i in range(4):
        assert np.array_equal(twins.pop(f"thread/{i}"), compiled["preset/default"]), f"thread {i}"
    assert twins.keys() == compiled.keys()
    different = [name for name in compiled if not np.array_equal(twins[name], compiled[name])]
    assert not different, different


def test_a_cold_cache_draws_at_once_and_says_so_once(tmp_path, fixed_view, ee_open):
    """An empty cache: the cues come from the twins, the notice is printed once; a warm cache: silence, compiled.

    The test holds the machine's compile lock, so the cold process finds "another compile running" and starts
    none (a real one takes tens of seconds). The processes import aimbot alone, not this suite's conftest, whose
    aimbot.warmup() would wait for that lock."""
    rgb, depth, camera = fixed_view
    expected = aimbot.shooting_line(rgb, depth, camera, ee_open)  # compiles (and caches) or loads
    code = f"""
import numpy as np, aimbot
from aimbot import synthetic
from aimbot.kernels import _KERNELS
camera = synthetic.fixed_camera({camera.width}, {camera.height})
rgb, depth = synthetic.Scene().render(camera)
ee = synthetic.gripper_pose(is_open=True)
images = [aimbot.shooting_line(rgb, depth, camera, ee) for _ in range(2)]
np.save({str(tmp_path / "out.npy")!r}, np.stack(images))
print(sum(len(k.signatures) for k in _KERNELS))
"""
    lock = MACHINE_LOCK.try_acquire()  # None: another process compiles right now, which serves as well
    try:
        cold = run_python(code, **{MODE_VARIABLE: "auto", "NUMBA_CACHE_DIR": str(tmp_path / "cache")})
    finally:
        MACHINE_LOCK.release(lock)
    assert cold.returncode == 0, cold.stderr
    assert cold.stderr == BACKGROUND_NOTICE.format(seconds=COMPILE_SECONDS) + "\n"
    assert cold.stdout.split() == ["0"]  # nothing compiled: twins
    assert (np.load(tmp_path / "out.npy") == expected).all()
    warm = run_python(code, **{MODE_VARIABLE: "auto"})
    assert warm.returncode == 0 and warm.stderr == ""
    assert int(warm.stdout) > 0  # loaded from the cache
    assert (np.load(tmp_path / "out.npy") == expected).all()


def test_warmup_leaves_nothing_to_compile():
    """After aimbot.warmup() none of the public cue calls, on any golden scene or the batch path, adds a compiled
    version of a kernel."""
    seconds = aimbot.warmup()
    assert seconds >= 0
    before = {k: len(k.signatures) for k in _KERNELS}
    panels()
    added = [k.py_func.__qualname__ for k in _KERNELS if len(k.signatures) != before[k]]
    assert not added, added


def test_twins_run_in_threads_beside_compiled_kernels(fixed_view, ee_open):
    """A twin called from several threads while compiled kernels run in others gives the compiled result."""
    from aimbot.kernels import twin
    from aimbot.trace import _is_visible

    _, depth, _ = fixed_view
    points = np.random.default_rng(0).uniform([0, 0, 0.1], [320, 240, 2.0], (500, 3))
    compiled = [_is_visible(depth, 1.0, u, v, z, 0.005, False) for u, v, z in points]
    python = twin(_is_visible)
    results: list[list[bool]] = [[] for _ in range(4)]

    def check(index: int) -> None:
        results[index] = [bool(python(depth, 1.0, u, v, z, 0.005, False)) for u, v, z in points]

    threads = [threading.Thread(target=check, args=(i,)) for i in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert all(result == compiled for result in results)


def test_the_kernels_module_depends_on_no_other_aimbot_module():
    """The dependency points one way: every module with kernels imports aimbot.kernels, never the reverse."""
    tree = ast.parse((ROOT / "src/aimbot/kernels.py").read_text())
    imported = [
        node.module if isinstance(node, ast.ImportFrom) else alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    ]
    assert not [name for name in imported if name and name.split(".")[0] == "aimbot"], imported


def test_processes_starting_at_once_start_one_compile(tmp_path, monkeypatch):
    """Several processes meeting a cold cache at once (data-loader workers, Ray tasks): the first takes the machine
    lock and hands it to the one background compile it starts; the others see it taken and start none, until the
    compile ends and frees it. (Each FirstCalls stands for a process: flock locks are per open file.)"""
    import aimbot.kernels as kernels

    monkeypatch.setattr(kernels, "LOCK_PATH", tmp_path / "compile.lock")
    children: list[int] = []

    def spawn(lock_fd: int) -> None:  # the child would inherit the descriptor: keep a copy, as it would
        children.append(os.dup(lock_fd))

    monkeypatch.setattr(kernels, "_spawn_background_compile", spawn)
    processes = [kernels.FirstCalls("auto") for _ in range(3)]
    assert all(process._start_background() for process in processes)  # all draw with twins meanwhile
    assert len(children) == 1
    monkeypatch.setattr(kernels, "POLL_S", 0.0)
    for process in processes:
        process._next_poll = 0.0  # poll now
    assert not any(process._background_done() for process in processes)  # still compiling
    os.close(children.pop())  # the compile ends
    assert all(process._background_done() for process in processes)
    assert not processes[0]._start_background()  # its own compile ended: it compiles what is left itself
    assert processes[1]._start_background() and len(children) == 1  # another cache's compile ended: it starts one
    os.close(children.pop())


def test_installs_filling_different_caches_take_different_compile_locks(tmp_path) -> None:
    """The compile lock is the cache's: a process whose numba cache lies elsewhere never waits for this one."""

    def lock_path(cache_dir: str | None) -> str:
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        if cache_dir is not None:
            env["NUMBA_CACHE_DIR"] = cache_dir
        code = "import aimbot.kernels as k; print(k.LOCK_PATH)"
        return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout

    assert lock_path(None) == lock_path(None)
    assert lock_path(str(tmp_path / "a")) != lock_path(None) != lock_path(str(tmp_path / "b"))


def test_every_module_defining_kernels_keys_the_cache():
    """KERNEL_MODULES lists exactly the package's files that define kernels (a kernel's compiled code includes the
    kernels it calls from the others, so an edit of any of them must make every cached kernel stale)."""
    package = ROOT / "src" / "aimbot"
    defining = {path.stem for path in package.glob("*.py") if "\n@kernel" in path.read_text()}
    assert set(KERNEL_MODULES) == defining | {"kernels"}
    assert not [path for path in package.glob("*/*.py") if "\n@kernel" in path.read_text()]
    assert {k.py_func.__module__.removeprefix("aimbot.") for k in _KERNELS} <= set(KERNEL_MODULES)


def test_an_edit_of_a_called_module_makes_the_callers_cache_stale(tmp_path):
    """A kernel compiled to the cache reads as compiled in a new process; after an edit of draw.py (another file,
    here its timestamp) it reads as not compiled, and its next call compiles it again (numba alone would keep it)."""
    import shutil

    shutil.copytree(ROOT / "src" / "aimbot", tmp_path / "aimbot", ignore=shutil.ignore_patterns("__pycache__"))
    code = """
import sys, numpy as np
from aimbot.camera import _camera_problem
from aimbot.kernels import compiled_on_disk
print(compiled_on_disk(_camera_problem))
if sys.argv[-1] == "call":
    _camera_problem(np.eye(3), np.eye(4), 1e-6)
"""
    env = {"PYTHONPATH": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "cache"), MODE_VARIABLE: "compiled"}

    def run(*args: str) -> str:
        done = subprocess.run([sys.executable, "-c", code, *args], env={**os.environ, **env}, capture_output=True,
                              text=True, timeout=600, cwd=tmp_path)  # fmt: skip
        assert done.returncode == 0, done.stderr
        return done.stdout.strip()

    assert run("call") == "False"  # compiles and caches
    assert run() == "True"
    draw = tmp_path / "aimbot" / "draw.py"
    stat = draw.stat()
    os.utime(draw, (stat.st_atime, stat.st_mtime + 10))
    assert run("call") == "False"  # stale: compiled again
    assert run() == "True"
