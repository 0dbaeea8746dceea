"""A dataset no one here wrote, end to end: recorded by LeRobot's own writer (today's LeRobot, 0.7), with two cameras,
native depth features, joint angles only and a calibration file beside it. The journey a user takes: a spec template
from the dataset (``aimbot inspect DATASET --write-spec``), its TODOs filled in by hand (:data:`ANSWERS`, a small and
explicit edit), ``aimbot inspect`` with it, ``aimbot augment`` with the default layout (LeRobot's own names), and the
output read back by LeRobot itself (0.7 and 0.4 for v3.0, 0.3 for v2.1), whose editing tools (delete an episode,
recompute statistics, change the task) then run on it.

Every LeRobot runs in its own venv (``make install`` builds them; see test_lerobot_own_reader.py).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

import aimbot  # noqa: E402
from aimbot import synthetic  # noqa: E402
from aimbot.cli import main as aimbot_main  # noqa: E402
from aimbot.datasets.lerobot import LeRobotReader  # noqa: E402
from aimbot.datasets.spec import check_spec, episode_inputs, load_spec, parse_spec  # noqa: E402
from aimbot.robot.kinematics import FRANKA_HAND_TCP, panda_forward_kinematics  # noqa: E402

from .test_joints_spec import joint_episode  # noqa: E402
from .test_lerobot_names import robomimic_file  # noqa: E402
from .test_spec import T as ROBOMIMIC_LENGTH  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
HERE = Path(__file__).parent
H, W, FPS = 64, 96, 10
LENGTHS = (5, 4)
TASK = "pick up the cube"
CAMERAS = ("front", "wrist")
NAMES = ["height", "width", "channels"]


def tool_venv(name: str) -> Path:
    venv = REPO / name
    if not (venv / ".installed").is_file():
        pytest.skip(f"LeRobot's own venv {name} is not installed: run `make {name}`")
    return venv


def run_in(venv: Path, script: str, *args: str, base: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env |= {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(base / "hf-home")}
    run = subprocess.run([str(venv / "bin/python"), str(HERE / script), *args], env=env, capture_output=True,
                         text=True, timeout=900)  # fmt: skip
    assert run.returncode == 0, f"{venv.name} {script} {args} failed:\n{run.stderr[-4000:]}"


def recorded_episodes():
    """Per episode the frames a robot logs (joint angles + gripper width, RGB, depth in uint16 millimetres with 0
    where nothing was measured), and the ground truth: the TCP poses, the fixed camera, the base pose."""
    episodes = []
    for i, n in enumerate(LENGTHS):
        episode, fixed, _, world_from_base = joint_episode(H, W, n, start=3 * i)
        state = episode.columns["observation.state"].astype(np.float32)
        poses = panda_forward_kinematics(state[:, :7], hand=FRANKA_HAND_TCP, world_from_base=world_from_base)
        frames = {"observation.state": state, "action": np.roll(state, -1, axis=0)}
        for camera in CAMERAS:
            depth = episode.columns[f"{camera}_depth"]
            millimetres = np.where(np.isfinite(depth), np.rint(depth * 1000.0), 0.0).astype(np.uint16)
            frames[f"observation.images.{camera}"] = episode.columns[camera]
            frames[f"observation.images.{camera}_depth"] = millimetres[..., None]
        episodes.append((frames, poses))
    return episodes, fixed, world_from_base


def lerobot_features() -> dict:
    state_names = [f"joint{j}" for j in range(1, 8)] + ["gripper_width"]
    features = {"observation.state": {"dtype": "float32", "shape": [8], "names": state_names},
                "action": {"dtype": "float32", "shape": [8], "names": state_names}}  # fmt: skip
    for camera in CAMERAS:
        features[f"observation.images.{camera}"] = {"dtype": "video", "shape": [H, W, 3], "names": NAMES}
        features[f"observation.images.{camera}_depth"] = {"dtype": "video", "shape": [H, W, 1], "names": NAMES,
                                                          "info": {"is_depth_map": True}}  # fmt: skip
    return features


#: What a person writes over each ``"TODO: ..."`` line of the template, by table and key: the line(s) replacing it.
#: The cameras' images are stored upright, their calibration is in calibration.json (the fixed camera's pose as
#: world_from_cam, the wrist camera's hand-eye pose), the arm logs joint angles only (the end effector is posed by
#: the built-in Panda's forward kinematics) and the gripper width is the state's last entry.
ANSWERS = {
    "cameras.front": {
        "orientation": 'orientation = "none"',
        "K": 'K = "file:calibration.json#cameras.front.intrinsics"',
        "cam_from_world": 'world_from_cam = "file:calibration.json#cameras.front.world_from_cam"',
    },
    "cameras.wrist": {
        "orientation": 'orientation = "none"',
        "K": 'K = "file:calibration.json#cameras.wrist.intrinsics"',
        "ee_from_cam": 'ee_from_cam = "file:calibration.json#cameras.wrist.ee_from_cam"',
    },
    "end_effector": {
        "position": 'joints = "observation.state[0:7]"\nrobot = "panda"',
        "rotation": "link_from_ee = {link_from_ee}",
        "rotation_convention": "world_from_base = {world_from_base}",
    },
    "gripper": {
        "key": 'key = "observation.state[7]"',
        "open_when": 'open_when = "above"',
        "threshold": "threshold = 0.04",
    },
}


def filled_in(template: str, answers: dict[str, dict[str, str]]) -> str:
    """``template`` with each ``key = "TODO: ..."`` line replaced by ``answers[table][key]``; every TODO must be
    answered and every answer used, so a template that asks for more (or less) fails here, not later."""
    table, out, used = "", [], set()
    for line in template.splitlines():
        header = re.fullmatch(r"\[(.+)\]", line.strip())
        table = header[1] if header else table
        todo = re.fullmatch(r'(\w+) = "TODO: .*"', line.strip())
        if todo:
            assert todo[1] in answers.get(table, {}), f"the template asks for {table}.{todo[1]}: {line}"
            used.add((table, todo[1]))
            line = answers[table][todo[1]]
        out.append(line)
    assert used == {(t, k) for t, keys in answers.items() for k in keys}, "answers the template did not ask for"
    return "\n".join(out) + "\n"


@pytest.fixture(scope="module")
def journey(tmp_path_factory, cli):
    """Record with LeRobot 0.7, write the calibration file, template the spec and fill it in, inspect, augment to
    v3.0 and v2.1 with the default layout."""
    v07 = tool_venv(".venv-lerobot-v07")
    base = tmp_path_factory.mktemp("journey")
    episodes, fixed, world_from_base = recorded_episodes()
    features = lerobot_features()
    stacked = {k: np.concatenate([f[k] for f, _ in episodes]) for k in features}
    index = np.concatenate([np.full(n, i) for i, n in enumerate(LENGTHS)])
    np.savez(base / "frames.npz", **stacked, episode_index=index, task=np.array([TASK] * len(LENGTHS)))
    (base / "features.json").write_text(json.dumps(features))
    root = base / "recorded"
    run_in(v07, "lerobot_record.py", str(base / "frames.npz"), str(base / "features.json"), str(root),
           "--fps", str(FPS), base=base)  # fmt: skip
    wrist_k = synthetic.intrinsics_from_fov(70.0, W, H)
    calibration = {"cameras": {
        "front": {"intrinsics": {"K": fixed.K.tolist(), "width": W, "height": H},
                  "world_from_cam": fixed.world_from_cam.tolist()},
        "wrist": {"intrinsics": {"K": wrist_k.tolist(), "width": W, "height": H},
                  "ee_from_cam": synthetic.EE_FROM_WRIST_CAM.tolist()},
    }}  # fmt: skip
    (base / "calibration.json").write_text(json.dumps(calibration))
    aimbot.robot.load_calibration(base / "calibration.json")  # the project's own calibration format, as-is
    spec = base / "spec.toml"
    # `aimbot inspect` in this process (the command's own code; a subprocess per call costs CI seconds)
    assert aimbot_main(["inspect", str(root), "--write-spec", str(spec)]) == 0
    template = spec.read_text()
    # What the features tell is guessed: both cameras, their depth (float, metres), the wrist camera by its name.
    for camera in CAMERAS:
        assert f'rgb = "observation.images.{camera}"' in template, template
        assert f'depth = "observation.images.{camera}_depth"' in template, template
    assert 'kind = "wrist"' in template
    assert aimbot_main(["inspect", str(root), "--spec", str(spec)]) == 2  # refused while TODOs remain
    poses = {"{link_from_ee}": FRANKA_HAND_TCP.flange_from_ee(), "{world_from_base}": world_from_base}
    answers = {table: dict(keys) for table, keys in ANSWERS.items()}
    for key, line in answers["end_effector"].items():
        for name, pose in poses.items():
            line = line.replace(name, json.dumps(pose.tolist()))
        answers["end_effector"][key] = line
    spec.write_text(filled_in(template, answers))
    assert aimbot_main(["inspect", str(root), "--spec", str(spec)]) == 0
    outputs = {}
    for sink in ("lerobot-v30", "lerobot-v21"):
        out = base / f"augmented-{sink}"
        # v3.0 with PNG images: LeRobot then returns exactly the pixels aimbot drew (depth stays a 12-bit video)
        images = ["--images", "image"] if sink == "lerobot-v30" else []
        done = cli.run("augment", str(root), str(out), "--spec", str(spec), "--format", sink, "--task", TASK, *images)
        assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-2000:]
        outputs[sink] = out
    return base, root, outputs, episodes, fixed


@pytest.fixture(scope="module")
def robomimic_outputs(tmp_path_factory):
    """A robomimic-style source (``obs/...`` keys: ``/`` in every name, 4x4 poses per frame, integer depth in
    millimetres), two demos, augmented to v3.0 and v2.1 with the default layout (in this process: the CLI's path
    is the journey's): ``{sink: output}``."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    base = tmp_path_factory.mktemp("robomimic")
    source, spec_path = robomimic_file(base, episodes=2)
    reader, spec = Hdf5Reader(source), load_spec(spec_path)
    outputs = {}
    for sink in ("lerobot-v30", "lerobot-v21"):
        outputs[sink] = base / sink
        writer, layout = open_sink(outputs[sink], sink, reader.metadata, spec=spec)  # no layout: the default
        # the instruction the journey names (without it the source's env name, "Lift", would be the task)
        augment_dataset(reader, writer, spec, layout=layout, progress=False, task=TASK)
    return outputs


@pytest.fixture(scope="module")
def lerobot_07_edits(journey, robomimic_outputs):
    """LeRobot 0.7 loads both v3.0 outputs and runs its editing tools on them, in one process (``lerobot_edit.py``):
    ``{"journey" | "robomimic": its work folder}``."""
    v07 = tool_venv(".venv-lerobot-v07")
    base = journey[0]
    work = {"journey": base / "edits", "robomimic": base / "edits-robomimic"}
    roots = {"journey": journey[2]["lerobot-v30"], "robomimic": robomimic_outputs["lerobot-v30"]}
    run_in(v07, "lerobot_edit.py", *(str(p) for name in work for p in (roots[name], work[name])), base=base)
    return work


def expected_augmented(root: Path, spec_path: Path):
    """Per episode and camera what aimbot draws on the recorded frames as aimbot reads them."""
    from aimbot.datasets.job import augment_columns

    reader = LeRobotReader(root)
    spec = load_spec(spec_path)
    out = []
    for index in reader.episode_indices():
        episode = reader.read_episode(index)
        raw = {name: episode.columns[spec.cameras[name].rgb].copy() for name in CAMERAS}
        drawn = augment_columns(episode, spec, aimbot.PRESETS["default"], reader.metadata)
        out.append({name: (raw[name], drawn[spec.cameras[name].rgb]) for name in CAMERAS})
    return out


def test_recorded_dataset_goes_through_template_inspect_augment_and_lerobot(journey, lerobot_07_edits):
    base, root, outputs, episodes, fixed = journey
    out = outputs["lerobot-v30"]
    info = json.loads((out / "meta/info.json").read_text())
    names = set(info["features"])
    assert {f"observation.images.{c}" for c in CAMERAS} | {f"observation.images.{c}_depth" for c in CAMERAS} <= names
    assert {"observation.state", "action"} <= names and not any("/" in n for n in names)
    assert not any(n.endswith("_raw") for n in names)
    for camera in CAMERAS:
        depth_info = info["features"][f"observation.images.{camera}_depth"]["info"]
        assert depth_info["is_depth_map"] is True and depth_info["depth_unit"] == "m"
    assert "aimbot" not in info  # LeRobot 0.6+ would warn about it and drop it on its next rewrite

    # The drawable spec the output carries fits the output's own features, without the source's metadata.
    reader = LeRobotReader(out)
    record = reader.metadata["aimbot"]
    own = parse_spec(record["drawable"]["spec"], source="output")
    assert check_spec(own, reader.features()) == []
    assert record["image_layout"] == {f"observation.images.{c}": "flipud" for c in CAMERAS}

    # LeRobot 0.7 loads it: every frame, no warning, depth in the millimetres its default promises.
    work = lerobot_07_edits["journey"]
    edits = json.loads((work / "edits.json").read_text())
    meta = json.loads((work / "dump/meta.json").read_text())
    frames = np.load(work / "dump/frames.npz")
    assert meta["lerobot_version"].startswith("0.7.") and meta["num_frames"] == sum(LENGTHS)
    assert meta["tasks"] == [TASK] * sum(LENGTHS)
    assert not [w for w in edits["warnings"] if "depth_unit" in w or "Unknown fields" in w], edits["warnings"]
    expected = expected_augmented(root, base / "spec.toml")
    start = 0
    for (recorded, poses), drawn in zip(episodes, expected, strict=True):
        n = len(poses)
        for camera in CAMERAS:
            raw, want = drawn[camera]
            got = frames[f"observation.images.{camera}"][start : start + n].transpose(0, 2, 3, 1) * 255.0
            np.testing.assert_array_equal(np.rint(got), want, err_msg=camera)  # PNG: aimbot's drawing, exactly
            depth_mm = frames[f"observation.images.{camera}_depth"][start : start + n, 0]
            seen = recorded[f"observation.images.{camera}_depth"][..., 0] > 0
            truth = recorded[f"observation.images.{camera}_depth"][..., 0].astype(np.float64)
            # 12-bit log codes over 0.01-10 m: within half a step (< 0.1% of the depth here) and rounding to 1 mm
            assert np.all(np.abs(depth_mm - truth)[seen] <= 0.0012 * truth[seen] + 1.0), camera
        # The cue lands where the end effector projects: what LeRobot loads at the projected TCP is the dot.
        uv, _ = fixed.project(poses[:, :3, 3])
        got = frames["observation.images.front"][start : start + n].transpose(0, 2, 3, 1) * 255.0
        raw = drawn["front"][0].astype(np.float64)
        for t in range(n):
            col, row = (int(round(float(c))) for c in uv[t])
            assert np.abs(got[t, row, col] - raw[t, row, col]).max() > 60, t
        start += n

    # Statistics by feature name; LeRobot's editing tools take the output and keep the drawable spec.
    assert {f"observation.images.{c}_depth" for c in CAMERAS} | {"observation.state"} <= set(edits["stats_keys"])
    assert (edits["deleted"]["episodes"], edits["deleted"]["frames"]) == (1, LENGTHS[1])
    assert {"observation.state", "action"} <= set(edits["recomputed_stats_keys"])
    kept = LeRobotReader(work / "deleted").metadata["aimbot"]["drawable"]
    assert kept == record["drawable"]
    retasked = LeRobotReader(work / "retasked")
    assert retasked.metadata["aimbot"]["drawable"] == record["drawable"]
    assert retasked.metadata["tasks"] == ["put the cube in the bowl"]
    cameras, _ = episode_inputs(own, retasked.read_episode(0))
    assert set(cameras) == set(CAMERAS)


ROBOMIMIC_CAMERAS = {f"observation.images.{c}{s}" for c in ("front", "wrist") for s in ("", "_depth")}


def test_default_names_of_a_robomimic_source_are_what_lerobot_07_loads_and_edits(robomimic_outputs, lerobot_07_edits):
    """The old default kept ``obs/front_image`` & co.: LeRobot's ``delete_episodes`` refused the names, ``load_stats``
    split them at ``/`` and ``recompute_stats`` failed on the 4x4 poses."""
    out = robomimic_outputs["lerobot-v30"]
    info = json.loads((out / "meta/info.json").read_text())
    assert ROBOMIMIC_CAMERAS | {"observation.state", "action", "camera.front.cam_from_world"} <= set(info["features"])
    assert not any("/" in name for name in info["features"])
    work = lerobot_07_edits["robomimic"]
    meta = json.loads((work / "dump/meta.json").read_text())
    edits = json.loads((work / "edits.json").read_text())
    assert meta["lerobot_version"].startswith("0.7.") and meta["num_frames"] == 2 * ROBOMIMIC_LENGTH
    assert set(meta["camera_keys"]) == ROBOMIMIC_CAMERAS
    assert not [w for w in edits["warnings"] if "depth_unit" in w or "Unknown fields" in w], edits["warnings"]
    # Statistics by feature name, depth included: what LeRobot finds is what aimbot wrote under that name (metres),
    # in the millimetres LeRobot's depth default promises (the feature's depth_unit tells it how to convert).
    depth = ["observation.images.front_depth", "observation.images.wrist_depth"]
    assert {*depth, "observation.state", "camera.front.cam_from_world"} <= set(edits["stats_keys"])
    written = json.loads((out / "meta/stats.json").read_text())
    for key in depth:
        found, metres = np.ravel(meta["stats"][key]["mean"]), np.ravel(written[key]["mean"])
        np.testing.assert_allclose(found, 1000.0 * metres, rtol=1e-6, err_msg=key)
    assert (edits["deleted"]["episodes"], edits["deleted"]["frames"]) == (1, ROBOMIMIC_LENGTH)
    assert {"observation.state", "action", "camera.front.cam_from_world"} <= set(edits["recomputed_stats_keys"])


@pytest.mark.parametrize(("sink", "venv", "version"), [("lerobot-v30", ".venv-lerobot-v30", "0.4."),
                                                       ("lerobot-v21", ".venv-lerobot-v21", "0.3.")])  # fmt: skip
def test_older_lerobot_reads_the_default_layout(journey, robomimic_outputs, sink, venv, version):
    """0.4 (v3.0) and openpi's 0.3 (v2.1) load both outputs of the default layout, cameras by LeRobot's names."""
    base, _, outputs, episodes, _ = journey
    work = {"journey": base / f"dump-{sink}", "robomimic": base / f"dump-robomimic-{sink}"}
    roots = {"journey": outputs[sink], "robomimic": robomimic_outputs[sink]}
    run_in(tool_venv(venv), "lerobot_dump.py", *(str(p) for name in work for p in (roots[name], work[name])), base=base)
    meta = json.loads((work["journey"] / "meta.json").read_text())
    assert meta["lerobot_version"].startswith(version) and meta["num_frames"] == sum(LENGTHS)
    assert set(meta["camera_keys"]) == {f"observation.images.{c}{s}" for c in CAMERAS for s in ("", "_depth")}
    frames = np.load(work["journey"] / "frames.npz")
    state = np.concatenate([f["observation.state"] for f, _ in episodes])
    np.testing.assert_array_equal(frames["observation.state"], state)
    # The robomimic-style source: its `state` column is LeRobot's observation.state, its cameras LeRobot's cameras.
    meta = json.loads((work["robomimic"] / "meta.json").read_text())
    assert meta["num_frames"] == 2 * ROBOMIMIC_LENGTH and set(meta["camera_keys"]) == ROBOMIMIC_CAMERAS
    written = LeRobotReader(robomimic_outputs[sink]).read_episode(0).columns["observation.state"]
    loaded = np.load(work["robomimic"] / "frames.npz")["observation.state"]
    np.testing.assert_array_equal(loaded[: len(written)], written.astype(np.float32))  # LeRobot's float32 tensors
