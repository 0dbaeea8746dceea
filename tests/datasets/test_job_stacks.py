"""Cue stacks in the datasets job: the trajectory from the episode's own end-effector positions before each
frame, the chunk preview from its recorded actions after it, mapped as the spec's [actions] table says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import aimbot

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")

from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import augment_dataset, open_sink  # noqa: E402
from aimbot.datasets.spec import SpecError, frame_inputs, load_spec, reorient  # noqa: E402

from .conftest import STEPS  # noqa: E402

HORIZON = 5
ACTIONS = f'\n[actions]\nkey = "actions"\nkind = "delta"\nscale_m = 0.05\nhorizon = {HORIZON}\n'


def spec_with_actions(spec: Path, tmp_path: Path) -> Path:
    path = tmp_path / "with_actions.aimbot.toml"
    path.write_text(spec.read_text() + ACTIONS)
    return path


def run(source: Path, spec: Path, out: Path, style: str, **kwargs):
    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, "hdf5", reader.metadata)
    return augment_dataset(reader, writer, spec, style, layout=layout, progress=False, **kwargs)


def test_trajectory_and_chunk_come_from_the_episode(regenerated, tmp_path) -> None:
    source, spec_path = regenerated
    spec_path = spec_with_actions(spec_path, tmp_path)
    out = tmp_path / "stacked.hdf5"
    report = run(source, spec_path, out, "default+trajectory+chunk", limit=1)
    assert report.written == (1,) and report.frames == STEPS
    spec, reader = load_spec(spec_path), Hdf5Reader(source)
    episode, drawn = reader.read_episode(1), Hdf5Reader(out).read_episode(1)
    positions = np.stack([frame_inputs(spec, episode, t, reader.metadata)[1].position for t in range(STEPS)])
    actions = episode.columns["actions"]
    assert np.linalg.norm(positions[-1] - positions[0]) > 0.02  # the scripted demo moves the gripper
    # "chunk" means metres per unit; the spec says these are OSC actions at 0.05 m per unit, and wins.
    stack = aimbot.CueStack(
        "expected", aimbot.PRESETS["default"], (aimbot.TrajectoryCue(), aimbot.ChunkCue(scale_m=0.05))
    )
    for t in (0, 1, STEPS // 2, STEPS - 2):
        views, ee = frame_inputs(spec, episode, t, reader.metadata)
        inputs = aimbot.CueInputs(history=positions[:t], chunk=actions[t : t + HORIZON])
        expected = aimbot.augment(views, ee, style=stack, inputs=inputs)
        for name, camera in spec.cameras.items():
            stored = drawn.columns[camera.rgb][t]
            assert np.array_equal(stored, reorient(expected.images[name], camera.orientation)), (name, t)
    # Not just the core cue: the extras changed frames where the path and the chunk are in view.
    core = aimbot.augment(*frame_inputs(spec, episode, STEPS // 2, reader.metadata), style="default")
    camera = spec.cameras["agentview"]
    assert not np.array_equal(
        drawn.columns[camera.rgb][STEPS // 2], reorient(core.images["agentview"], camera.orientation)
    )
    with h5py.File(out) as f:
        record = json.loads(f["data"].attrs["aimbot"])
    assert record["style"]["name"] == "default+trajectory+chunk"
    assert record["style"]["parameters"]["extras"][1]["scale_m"] == 0.05
    assert record["drawable"]["spec"]["actions"]["kind"] == "delta"


def test_the_trajectory_of_frame_t_uses_only_the_frames_before_it(regenerated, tmp_path) -> None:
    source, spec_path = regenerated
    out = tmp_path / "trajectory.hdf5"
    run(source, spec_path, out, "trajectory", limit=1)  # no chunk cue: no [actions] needed
    raw, drawn = Hdf5Reader(source).read_episode(1), Hdf5Reader(out).read_episode(1)
    spec = load_spec(spec_path)
    for camera in spec.cameras.values():
        assert np.array_equal(drawn.columns[camera.rgb][0], raw.columns[camera.rgb][0])  # no past yet
    agentview = spec.cameras["agentview"].rgb  # the wrist camera looks ahead of the path, not back at it
    assert not np.array_equal(drawn.columns[agentview][-1], raw.columns[agentview][-1])


def test_a_chunk_cue_without_the_specs_actions_is_refused_before_any_work(regenerated, tmp_path) -> None:
    source, spec_path = regenerated
    out = tmp_path / "refused.hdf5"
    with pytest.raises(SpecError, match=r"style: 'default\+chunk' previews an action chunk.*\[actions\]"):
        run(source, spec_path, out, "default+chunk")
    assert not out.exists()


def test_spec_actions_table_is_checked(regenerated, tmp_path) -> None:
    _, spec_path = regenerated
    base = spec_path.read_text()
    cases = {
        '[actions]\nkey = "actions"\n': "actions.kind is missing",
        '[actions]\nkey = "actions"\nkind = "delta"\n': "actions.scale_m is missing",
        '[actions]\nkey = "actions"\nkind = "relative"\n': "actions.kind: 'relative' is not one of",
        '[actions]\nkey = "actions"\nkind = "absolute"\nhorizon = 0\n': "actions.horizon: 0",
        '[actions]\nkind = "absolute"\n': "needs key",
    }
    for table, message in cases.items():
        path = tmp_path / "bad.aimbot.toml"
        path.write_text(base + "\n" + table)
        with pytest.raises(SpecError, match=message):
            load_spec(path)
    path = tmp_path / "missing.aimbot.toml"
    path.write_text(base + '\n[actions]\nkey = "no_such_actions"\nkind = "absolute"\n')
    with pytest.raises(SpecError, match="actions.key: column 'no_such_actions' not found"):
        run(regenerated[0], path, tmp_path / "never.hdf5", "default+chunk_absolute")


def test_cli_takes_a_stack_name(regenerated, tmp_path, cli) -> None:
    source, spec_path = regenerated
    done = cli.run("augment", str(source), str(tmp_path / "out.hdf5"), "--spec", str(spec_path), "--quiet",
                   "--style", "default+chunk", "--limit", "1", "--format", "hdf5")  # fmt: skip
    assert done.returncode == 2 and "does not say what the actions are" in done.stderr
    with_actions = spec_with_actions(spec_path, tmp_path)
    done = cli.run("augment", str(source), str(tmp_path / "out.hdf5"), "--spec", str(with_actions), "--quiet",
                   "--style", "default+trajectory+chunk", "--limit", "1", "--format", "hdf5")  # fmt: skip
    assert done.returncode == 0, done.stderr
    with h5py.File(tmp_path / "out.hdf5") as f:
        assert json.loads(f["data"].attrs["aimbot"])["style"]["name"] == "default+trajectory+chunk"
