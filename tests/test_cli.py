"""`aimbot render` and the JSON/PNG/NPY readers it uses, run as a user would."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from aimbot import InputError, shooting_line
from aimbot.io import camera_from_dict, end_effector_from_dict, load_depth
from aimbot.synthetic import Scene, fixed_camera, gripper_pose


@pytest.fixture
def frame_files(tmp_path):
    camera = fixed_camera(200, 150)
    rgb, depth = Scene().render(camera)
    ee = gripper_pose()
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "depth.npy", depth)
    millimetres = np.where(np.isfinite(depth), np.round(depth * 1000), 0).astype(np.uint16)
    Image.fromarray(millimetres).save(tmp_path / "depth.png")
    (tmp_path / "camera.json").write_text(
        json.dumps(
            {"K": camera.K.tolist(), "width": 200, "height": 150, "world_from_cam": camera.world_from_cam.tolist()}
        )
    )
    (tmp_path / "ee.json").write_text(
        json.dumps({"position": ee.position.tolist(), "quat": ee.quat.tolist(), "quat_order": "xyzw", "is_open": True})
    )
    return tmp_path, rgb, depth, camera, ee


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "aimbot.cli", *args], capture_output=True, text=True, timeout=120)


def render_args(folder, depth="depth.npy", camera="camera.json"):
    """``aimbot render`` on the files of ``frame_files``, writing out.png."""
    files = {"--rgb": "rgb.png", "--depth": depth, "--camera": camera, "--ee": "ee.json", "--out": "out.png"}
    return ["render", *(item for flag, name in files.items() for item in (flag, str(folder / name)))]


def test_render_writes_the_augmented_png(frame_files):
    folder, rgb, depth, camera, ee = frame_files
    result = run_cli(*render_args(folder))
    assert result.returncode == 0, result.stderr
    assert "wrote" in result.stdout
    written = np.asarray(Image.open(folder / "out.png"))
    assert np.array_equal(written, shooting_line(rgb, depth, camera, ee))


def test_render_16_bit_png_needs_a_scale(frame_files):
    folder, *_ = frame_files
    args = render_args(folder, depth="depth.png")
    result = run_cli(*args)
    assert result.returncode == 2 and "depth_scale" in result.stderr and "Traceback" not in result.stderr
    assert run_cli(*args, "--depth-scale", "0.001", "--kind", "wrist", "--style", "bullseye").returncode == 0


def test_render_reports_a_bad_file_clearly(frame_files):
    folder, *_ = frame_files
    (folder / "bad.json").write_text(json.dumps({"K": np.eye(3).tolist(), "width": 200, "height": 150}))
    result = run_cli(*render_args(folder, camera="bad.json"))
    assert result.returncode == 2
    assert (
        f"{folder / 'bad.json'}: gives poses none; give exactly one of cam_from_world, world_from_cam, pose6"
        in result.stderr
    )


def test_styles_lists_every_preset():
    result = run_cli("styles", "--names")  # core styles first, then the extra cues (tests/test_cues.py)
    assert result.returncode == 0
    assert result.stdout.split()[:10] == [
        "default",
        "plain_color",
        "grasp_sense",
        "fixed_length",
        "small_scale",
        "bullseye",
        "random",
        "calibration_noise",
        "aimbot_libero",
        "official_libero",
    ]


def test_camera_and_end_effector_formats_agree():
    camera = fixed_camera(64, 48)
    as_pose = {"K": camera.K.tolist(), "width": 64, "height": 48, "cam_from_world": camera.cam_from_world.tolist()}
    np.testing.assert_allclose(camera_from_dict(as_pose).world_from_cam, camera.world_from_cam, atol=1e-12)
    pose6 = {"K": camera.K.tolist(), "width": 64, "height": 48, "pose6": [0.1, 0.2, 0.3, 90, 0, 45], "degrees": True}
    assert camera_from_dict(pose6).world_from_cam[0, 3] == pytest.approx(0.1)
    ee = gripper_pose()
    forms = [
        {
            "position": ee.position.tolist(),
            "quat": ee.quat[[3, 0, 1, 2]].tolist(),
            "quat_order": "wxyz",
            "is_open": True,
        },
        {"matrix": ee.world_from_ee.tolist(), "is_open": True},
        {"position": ee.position.tolist(), "rotation": ee.rotation.tolist(), "is_open": True},
        {"position": ee.position.tolist(), "euler": [215.0, 0.0, 0.0], "degrees": True, "is_open": True},
    ]
    for form in forms:
        np.testing.assert_allclose(end_effector_from_dict(form).rotation, ee.rotation, atol=1e-9)
    with pytest.raises(InputError, match='^ee: lacks "is_open"'):
        end_effector_from_dict({"position": [0, 0, 0], "quat": [0, 0, 0, 1]})


def test_ee_file_errors_name_the_file(tmp_path):
    # Every error about an end-effector file's keys names the file, as the missing quat_order's always did.
    bad = {"position": [0, 0, 0], "quat": [0, 0, 0, 1], "quat_order": "xyzw"}
    path = tmp_path / "ee.json"
    for data, problem in ((bad, 'lacks "is_open"'), (bad | {"is_open": "yes"}, '"is_open" is "yes"'),
                          (bad | {"is_open": True, "position": [0, 0]}, "position")):  # fmt: skip
        path.write_text(json.dumps(data))
        with pytest.raises(InputError, match=f"^{re.escape(str(path))}: .*{re.escape(problem)}"):
            end_effector_from_dict(path)


def test_load_depth_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_depth(tmp_path / "missing.npy")
    np.save(tmp_path / "mm.npy", np.ones((4, 4), np.uint16))
    with pytest.raises(InputError, match="depth_scale"):
        load_depth(tmp_path / "mm.npy")


def test_compile_notice_only_when_the_kernel_cache_is_cold(tmp_path, fixed_view, ee_open):
    """Cold cache (an empty NUMBA_CACHE_DIR): the notice; after a compile saved to the cache: silence."""
    import os

    from aimbot.kernels import COMPILE_NOTICE, COMPILE_SECONDS

    code = "import sys; from aimbot.kernels import announce_compilation as a; sys.exit(0 if a() else 1)"
    cold = subprocess.run([sys.executable, "-c", code], env={**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)},
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert cold.returncode == 0 and cold.stderr == COMPILE_NOTICE.format(seconds=COMPILE_SECONDS) + "\n"
    rgb, depth, camera = fixed_view
    shooting_line(rgb, depth, camera, ee_open)  # compiles (and saves) or loads the single-frame kernel
    warm = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert warm.returncode == 1 and warm.stderr == ""


def test_render_prints_the_compile_notice_on_a_cold_cache(frame_files, monkeypatch, capsys):
    import aimbot.kernels
    from aimbot.cli import main

    folder, *_ = frame_files
    monkeypatch.setattr(aimbot.kernels, "compiled_on_disk", lambda *dispatchers: False)
    monkeypatch.setattr(aimbot.kernels.FIRST_CALLS, "_printed", set())  # not yet said in this process
    assert main(render_args(folder)) == 0
    assert capsys.readouterr().err.startswith("aimbot: compiling the cue kernels once (")


def test_the_demo_runtime_is_stated_once():
    """``aimbot demo --help``, the README and docs/sim.md give the same runtime (the one in aimbot.sim.cli)."""
    from pathlib import Path

    from aimbot.sim.cli import DEFAULT_RUNTIME

    root = Path(__file__).resolve().parents[1]
    for text in (
        run_cli("demo", "--help").stdout,
        (root / "README.md").read_text(),
        (root / "docs/sim.md").read_text(),
    ):
        assert DEFAULT_RUNTIME in " ".join(text.split())


def test_render_says_when_the_end_effector_is_out_of_view(frame_files):
    """A cue that cannot be drawn is not a silent no-op: the file is written as the input, and stderr says why."""
    folder, rgb, *_ = frame_files
    ee = json.loads((folder / "ee.json").read_text())
    (folder / "ee.json").write_text(json.dumps({**ee, "position": [5.0, 5.0, 0.3]}))  # far outside the view
    result = run_cli(*render_args(folder))
    assert result.returncode == 0, result.stderr
    assert np.array_equal(np.asarray(Image.open(folder / "out.png")), rgb)
    warning = [line for line in result.stderr.splitlines() if "warning" in line]
    assert len(warning) == 1 and warning[0].startswith("aimbot render: warning: no shooting line drawn: ")
    assert "outside the 200x150 image" in warning[0]
    (folder / "ee.json").write_text(json.dumps(ee))
    assert "warning" not in run_cli(*render_args(folder)).stderr


def test_example_writes_a_frame_and_the_render_line_that_draws_it(tmp_path):
    import shlex

    from aimbot.synthetic import fixed_camera, gripper_pose

    result = run_cli("example", str(tmp_path / "sample"), "--size", "160x120")
    assert result.returncode == 0, result.stderr
    command = shlex.split(result.stdout.strip().splitlines()[-1])
    assert command[:2] == ["aimbot", "render"]
    drawn = run_cli(*command[1:])
    assert drawn.returncode == 0 and "warning" not in drawn.stderr, drawn.stderr
    raw = np.asarray(Image.open(tmp_path / "sample" / "rgb.png"))
    out = np.asarray(Image.open(tmp_path / "sample" / "out.png"))
    assert raw.shape == (120, 160, 3)
    u, v = fixed_camera(160, 120).project(gripper_pose().position[None])[0][0]
    patch = (slice(int(v) - 2, int(v) + 3), slice(int(u) - 2, int(u) + 3))
    assert np.any(out[patch] != raw[patch])  # the cue starts where the end-effector projects
    again = run_cli("example", str(tmp_path / "sample"))
    assert again.returncode == 2 and "already holds rgb.png" in again.stderr and "Traceback" not in again.stderr


def test_render_refused_by_the_file_size_limit_is_one_error_line(frame_files):
    """EFBIG (``ulimit -f``) is an OSError like a full disk: one error line, exit 2, nothing left behind."""
    import resource
    import signal

    folder, *_ = frame_files
    assert run_cli(*render_args(folder)).returncode == 0  # the kernels are cached: the limited run writes no cache

    def limit_file_size():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead of a kill
        resource.setrlimit(resource.RLIMIT_FSIZE, (2048, 2048))

    (folder / "out.png").unlink()
    done = subprocess.run([sys.executable, "-m", "aimbot.cli", *render_args(folder)], capture_output=True, text=True,
                          timeout=120, preexec_fn=limit_file_size)  # fmt: skip
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aimbot render: error: out: cannot write "), done.stderr
    assert "File too large" in lines[0] and "ulimit -f" in lines[0]
    assert not any(folder.glob("*out*.png")) and not any(folder.glob(".aimbot-*"))
