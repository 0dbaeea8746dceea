"""``--layout lerobot`` from a robomimic-style source: LeRobot's feature names, flat calibration columns, a state
vector, the drawable spec renamed with them, and ``--keep-raw`` refused (it would be a second input camera)."""

import json

import numpy as np
import pytest

pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

from aimbot.cli import main as aimbot_main  # noqa: E402
from aimbot.datasets.episode import Episode  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader, Hdf5Writer, to_libero_layout  # noqa: E402
from aimbot.datasets.job import augment_dataset, open_sink, same_layout  # noqa: E402
from aimbot.datasets.lerobot import LeRobotFormat, LeRobotNames, LeRobotReader, LeRobotWriter  # noqa: E402
from aimbot.datasets.spec import check_spec, episode_inputs, load_spec, parse_spec  # noqa: E402
from aimbot.errors import InputError  # noqa: E402

from .test_spec import SPEC_TOML, scene_episode  # noqa: E402


def robomimic_file(folder, episodes=1, env_name="Lift"):
    """The spec tests' synthetic episode as a robomimic HDF5 file of ``episodes`` demos (``obs/...`` keys, a 4x4 pose
    per frame, a ``next_obs`` copy, actions, robomimic's ``env_args`` naming ``env_name`` unless it is None), its
    spec and calibration file beside it: ``(source, spec path)``."""
    episode, fixed, _, ee_from_cam = scene_episode()
    columns = dict(episode.columns)
    columns["next_obs/front_image"] = columns["obs/front_image"]
    columns["actions"] = np.zeros((episode.length, 7), np.float32)
    for index in range(episodes):
        Hdf5Writer(folder / "src.hdf5").write_episode(Episode(index, columns, attrs=episode.attrs))
    attrs = {"wrist_K": episode.attrs["wrist_K"]}
    if env_name is not None:
        attrs["env_args"] = {"env_name": env_name, "type": 1, "env_kwargs": {"control_freq": 20}}
    writer = Hdf5Writer(folder / "src.hdf5", data_attrs=attrs)
    writer.finalize({})
    (folder / "calib.json").write_text(
        json.dumps({"front": {"K": fixed.K.tolist()}, "wrist": {"ee_from_cam": ee_from_cam.tolist()}})
    )
    (folder / "spec.toml").write_text(SPEC_TOML)
    return folder / "src.hdf5", folder / "spec.toml"


@pytest.fixture
def robomimic_source(tmp_path):
    """:func:`robomimic_file` with one demo."""
    return robomimic_file(tmp_path)


def test_lerobot_layout_names_features_as_lerobot_does(robomimic_source, tmp_path):
    source, spec_path = robomimic_source
    reader = Hdf5Reader(source)
    spec = load_spec(spec_path)
    writer, layout = open_sink(tmp_path / "out", "lerobot-v30", reader.metadata, layout="lerobot", spec=spec)
    assert isinstance(layout, LeRobotNames)
    augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
    out = LeRobotReader(tmp_path / "out")
    features = out.features()
    assert {
        "observation.images.front", "observation.images.front_depth", "observation.images.wrist",
        "observation.images.wrist_depth", "camera.front.cam_from_world", "observation.state",
        "observation.gripper_qpos", "action",
    } <= set(features)  # fmt: skip
    assert not any("/" in name for name in features) and not any(n.startswith("next_obs") for n in features)
    assert features["camera.front.cam_from_world"].shape == (16,)  # flat: LeRobot's statistics take one axis
    assert features["observation.images.front_depth"].kind == "depth"
    src = reader.read_episode(reader.episode_indices()[0])
    got = out.read_episode(0)
    np.testing.assert_array_equal(got.columns["observation.state"], src.columns["state"])  # `state` is the state
    np.testing.assert_array_equal(
        got.columns["camera.front.cam_from_world"], src.columns["obs/front_cam_from_world"].reshape(-1, 16)
    )
    # The output's own spec names its renamed features and gives back the source's inputs.
    own = parse_spec(out.metadata["aimbot"]["drawable"]["spec"], source="output")
    assert own.cameras["front"].rgb == "observation.images.front"
    assert own.end_effector.position == "observation.state[0:3]"
    assert check_spec(own, features) == []
    want_cams, want_ee = episode_inputs(spec, src, reader.metadata)
    got_cams, got_ee = episode_inputs(own, got)
    np.testing.assert_array_equal(got_cams["front"].camera.cam_from_world, want_cams["front"].camera.cam_from_world)
    np.testing.assert_array_equal(got_cams["wrist"].camera.K, want_cams["wrist"].camera.K)
    np.testing.assert_array_equal(got_ee.position, want_ee.position)
    assert out.metadata["aimbot"]["image_layout"]["observation.images.front"] == "opengl"


def test_lerobot_layout_builds_a_state_and_refuses_keep_raw(robomimic_source, tmp_path):
    source, spec_path = robomimic_source
    reader = Hdf5Reader(source)
    spec = load_spec(spec_path)
    layout = LeRobotNames.for_spec(spec)
    # A source without a `state` column: observation.state is what the spec's end effector and gripper read.
    episode = reader.read_episode(reader.episode_indices()[0])
    columns = {("obs/ee" if k == "state" else k): v for k, v in episode.columns.items()}
    renamed = LeRobotNames.for_spec(parse_spec(_moved_state(spec_path)))(Episode(0, columns))
    np.testing.assert_array_equal(
        renamed.columns["observation.state"],
        np.concatenate([columns["obs/ee"], columns["obs/gripper_qpos"]], axis=1).astype(np.float32),
    )
    writer, _ = open_sink(tmp_path / "raw", "lerobot-v30", reader.metadata, layout="lerobot", spec=spec)
    with pytest.raises(InputError, match=r"^keep_raw: LeRobot takes every image feature as a policy input camera"):
        augment_dataset(reader, writer, spec, layout=layout, keep_raw=True, progress=False)
    assert not (tmp_path / "raw").exists()
    with pytest.raises(InputError, match=r"^spec: layout 'lerobot' \(a LeRobot sink's default\) names features after"):
        open_sink(tmp_path / "x", "lerobot-v30", reader.metadata, layout="lerobot")


def _moved_state(spec_path):
    import tomllib

    document = tomllib.loads(spec_path.read_text())
    document["end_effector"] |= {"position": "obs/ee[0:3]", "rotation": "obs/ee[3:7]"}
    for camera in document["cameras"].values():
        for key, value in camera.items():
            if isinstance(value, str) and value.startswith("file:"):
                camera[key] = value.replace("file:", f"file:{spec_path.parent}/")
    return document


def test_lerobot_sinks_name_features_as_lerobot_does_by_default(robomimic_source, tmp_path):
    """No layout named: LeRobot's names for every LeRobot sink (``open_sink`` and ``augment_dataset`` with a
    ``LeRobotWriter``), the source's for HDF5 ones; ``same`` keeps the source's names when asked for."""
    source, spec_path = robomimic_source
    reader = Hdf5Reader(source)
    spec = load_spec(spec_path)
    for sink in ("lerobot-v21", "lerobot-v30"):
        assert isinstance(open_sink(tmp_path / sink, sink, reader.metadata, spec=spec)[1], LeRobotNames), sink
    assert open_sink(tmp_path / "same", "lerobot-v30", reader.metadata, layout="same")[1] is same_layout
    assert open_sink(tmp_path / "out.hdf5", "hdf5", reader.metadata)[1] is same_layout
    assert open_sink(tmp_path / "libero", "libero-hdf5", reader.metadata)[1] is to_libero_layout
    with pytest.raises(InputError, match=r"^spec: .* pass the source's spec, or layout='same'"):
        open_sink(tmp_path / "x", "lerobot-v30", reader.metadata)  # the default needs the spec's camera names
    writer = LeRobotWriter(tmp_path / "api", LeRobotFormat(version="v3.0"))
    augment_dataset(reader, writer, spec, progress=False)  # no layout: the writer's default
    features = LeRobotReader(tmp_path / "api").features()
    named = {"observation.images.front", "observation.images.wrist_depth", "observation.state", "action"}
    assert named <= set(features)
    assert not any("/" in name for name in features)


def test_keep_raw_with_the_default_layout_is_one_line_naming_the_way_out(robomimic_source, tmp_path, capsys):
    source, spec_path = robomimic_source
    out = tmp_path / "out"
    code = aimbot_main(["augment", str(source), str(out), "--spec", str(spec_path), "--keep-raw", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("aimbot augment: error: keep_raw: LeRobot takes every image feature as a policy input")
    assert "--layout same" in err and "aimbot regenerate --format lerobot-v30" in err
    assert not out.exists()


def test_a_lerobot_output_without_any_instruction_is_refused_before_anything_is_written(tmp_path):
    # A source without language instruction or environment name: LeRobot 0.4 and 0.7 would not load the output (an
    # episode without a task), so the job stops first, naming what to pass.
    source, spec_path = robomimic_file(tmp_path, env_name=None)
    reader, spec = Hdf5Reader(source), load_spec(spec_path)
    for sink in ("lerobot-v30", "lerobot-v21"):
        writer, layout = open_sink(tmp_path / sink, sink, reader.metadata, spec=spec)
        with pytest.raises(InputError, match=r"^task: is not given .* --instruction TEXT"):
            augment_dataset(reader, writer, spec, layout=layout, progress=False)
        assert not (tmp_path / sink).exists() or not any((tmp_path / sink).iterdir())
    with pytest.raises(Exception, match="episode 0: has no language instruction; pass the instruction"):
        LeRobotWriter(tmp_path / "direct", LeRobotFormat(fps=10)).write_episode(Episode(0, {"x": np.zeros((2, 3))}))
    augment_dataset(reader, open_sink(tmp_path / "named", "lerobot-v30", reader.metadata, spec=spec)[0], spec,
                    progress=False, task="lift the cube")  # fmt: skip
    assert LeRobotReader(tmp_path / "named").read_episode(0).task == "lift the cube"
