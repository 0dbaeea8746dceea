"""The declarative spec: parsing, validation against features, and building core inputs."""

import json
import re

import numpy as np
import pytest

import aimbot
from aimbot import synthetic
from aimbot.datasets.episode import DatasetError, Episode, FeatureInfo
from aimbot.datasets.spec import (
    SpecError,
    check_spec,
    end_effector_poses,
    episode_inputs,
    frame_inputs,
    load_spec,
    parse_spec,
    reorient,
    spec_document,
    validate_spec,
)

H, W, T = 60, 80, 3

SPEC_TOML = """
[cameras.front]
rgb = "obs/front_image"
depth = "obs/front_depth"
depth_unit = "mm"
kind = "fixed"
orientation = "flip_vertical"
K = "file:calib.json#front.K"
cam_from_world = "obs/front_cam_from_world"

[cameras.wrist]
rgb = "obs/wrist_image"
depth = "obs/wrist_depth"
kind = "wrist"
K = "attr:wrist_K"
ee_from_cam = "file:calib.json#wrist.ee_from_cam"

[end_effector]
position = "state[0:3]"
rotation = "state[3:7]"
rotation_convention = "quat_xyzw"

[gripper]
key = "obs/gripper_qpos"
reduce = "difference"
open_when = "above"
threshold = 0.02
"""


def scene_episode():
    """An episode of the analytic synthetic scene: a fixed and a wrist camera, EE moving in x."""
    scene = synthetic.Scene()
    fixed = synthetic.fixed_camera(W, H)
    ees, rgbs, depths, wrgbs, wdepths, wposes = [], [], [], [], [], []
    for t in range(T):
        ee = synthetic.gripper_pose(position=(0.06 - 0.02 * t, -0.12, 0.22), is_open=t < 2)
        rgb, depth = scene.render(fixed)
        wcam = synthetic.wrist_camera(ee, W, H)
        wrgb, wdepth = scene.render(wcam)
        ees.append(ee)
        rgbs.append(rgb)
        depths.append(depth)
        wrgbs.append(wrgb)
        wdepths.append(wdepth)
        wposes.append(np.linalg.inv(ee.world_from_ee) @ wcam.world_from_cam)  # ee_from_cam
    state = np.stack([np.r_[e.position, e.quat] for e in ees])
    grip = np.array([[0.04, -0.04] if e.is_open else [0.0, 0.0] for e in ees])
    depth_mm = np.rint(np.stack(depths) * 1000).astype(np.uint16)
    columns = {
        "obs/front_image": reorient(np.stack(rgbs), "flip_vertical").copy(),
        "obs/front_depth": reorient(depth_mm, "flip_vertical", channels=False).copy(),
        "obs/front_cam_from_world": np.broadcast_to(fixed.cam_from_world, (T, 4, 4)).copy(),
        "obs/wrist_image": np.stack(wrgbs),
        "obs/wrist_depth": np.stack(wdepths),
        "state": state,
        "obs/gripper_qpos": grip,
    }
    wrist_K = synthetic.wrist_camera(ees[0], W, H).K
    episode = Episode(0, columns, attrs={"wrist_K": wrist_K.tolist()})
    return episode, fixed, ees, wposes[0]


def features_of(episode):
    from aimbot.datasets.hdf5 import classify

    return {
        k: FeatureInfo(str(v.dtype), tuple(v.shape[1:]), classify(k, v.dtype, tuple(v.shape[1:])))  # type: ignore[arg-type]
        for k, v in episode.columns.items()
    }


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    episode, fixed, ees, ee_from_cam = scene_episode()
    d = tmp_path_factory.mktemp("spec")
    (d / "calib.json").write_text(
        json.dumps({"front": {"K": fixed.K.tolist()}, "wrist": {"ee_from_cam": ee_from_cam.tolist()}})
    )
    (d / "spec.toml").write_text(SPEC_TOML)
    return load_spec(d / "spec.toml"), episode, fixed, ees


def test_spec_fits_features(setup):
    spec, episode, _, _ = setup
    assert check_spec(spec, features_of(episode), episode.attrs) == []
    validate_spec(spec, features_of(episode), episode.attrs)
    assert spec.cameras["front"].depth_scale == 0.001


def test_check_spec_names_missing_and_misshapen_keys(setup):
    spec, episode, _, _ = setup
    feats = features_of(episode)
    del feats["obs/wrist_depth"]
    feats["obs/front_cam_from_world"] = FeatureInfo("float64", (3, 4), "numeric")
    feats["state"] = FeatureInfo("float64", (5,), "numeric")
    feats["obs/front_image"] = FeatureInfo("uint8", (H, W), "numeric")
    problems = check_spec(spec, feats, {})
    text = "\n".join(problems)
    assert "cameras.wrist.depth: key 'obs/wrist_depth' not found" in text
    assert (
        "cameras.front.cam_from_world: 'obs/front_cam_from_world' has per-frame shape (3, 4), expected (4, 4)" in text
    )
    assert "end_effector.rotation: 'state[3:7]' has per-frame shape (2,), expected (4,)" in text
    assert "cameras.front.rgb: 'obs/front_image' is numeric uint8" in text
    assert "cameras.wrist.K: attribute 'attr:wrist_K' not found" in text
    with pytest.raises(SpecError, match="does not fit"):
        validate_spec(spec, feats, {})


def test_integer_depth_without_unit_is_flagged(setup):
    _, episode, fixed, _ = setup
    spec = parse_spec(
        {
            "cameras": {
                "front": {
                    "rgb": "obs/front_image",
                    "depth": "obs/front_depth",
                    "K": fixed.K.tolist(),
                    "cam_from_world": fixed.cam_from_world.tolist(),
                }
            },
            "end_effector": {"pose": "pose"},
            "gripper": {"key": "g"},
        }
    )
    problems = check_spec(spec, features_of(episode))
    assert any("uint16; set depth_unit" in p for p in problems)
    assert any("end_effector.pose: key 'pose' not found" in p for p in problems)


def test_parse_errors_name_the_entry():
    with pytest.raises(SpecError, match=r"cameras.a.depth is missing"):
        parse_spec({"cameras": {"a": {"rgb": "x", "K": "k", "cam_from_world": "c"}}})
    with pytest.raises(SpecError, match=r"exactly one of cam_from_world"):
        parse_spec({"cameras": {"a": {"rgb": "x", "depth": "d", "K": "k"}}})
    base = {"cameras": {"a": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}}}
    with pytest.raises(SpecError, match=r"rotation_convention: 'quat_abcd'"):
        parse_spec(
            {
                **base,
                "end_effector": {"position": "p", "rotation": "r", "rotation_convention": "quat_abcd"},
                "gripper": {"key": "g"},
            }
        )
    with pytest.raises(SpecError, match=r"orientation: 'upside'"):
        parse_spec({"cameras": {"a": {**base["cameras"]["a"], "orientation": "upside"}}})
    with pytest.raises(SpecError, match=r"\[gripper\]"):
        parse_spec({**base, "end_effector": {"pose": "p"}})


@pytest.mark.parametrize(
    ("typo", "path", "suggestion"),
    [
        (('kind = "wrist"', 'kindd = "wrist"'), "cameras.wrist.kindd: unknown key", "did you mean 'kind'?"),
        (("rotation_convention =", "rotation_conventoin ="), "end_effector.rotation_conventoin: unknown key",
         "did you mean 'rotation_convention'?"),
        (("[gripper]", "[gripperr]"), "gripperr: unknown table", "did you mean 'gripper'?"),
        (("[cameras.wrist]", "[cameras.wrist.extras]\nnote = 1\n[cameras.wrist]"),
         "cameras.wrist.extras: unknown table", "remove it or use one of: rgb,"),
        (("threshold = 0.02", "treshold = 0.02"), "gripper.treshold: unknown key", "did you mean 'threshold'?"),
        (("[end_effector]", "[actions]\nkey = 'state'\nkind = 'absolute'\nhorizn = 3\n[end_effector]"),
         "actions.horizn: unknown key", "did you mean 'horizon'?"),
    ],
    ids=["camera-kind", "rotation-convention", "gripper-table", "camera-subtable", "gripper-key", "actions-key"],
)  # fmt: skip
def test_unknown_keys_and_tables_are_rejected_with_the_closest_name(tmp_path, typo, path, suggestion):
    """A misspelt key would otherwise fall back to a default (a wrist camera drawn as fixed, xyzw assumed)."""
    assert typo[0] in SPEC_TOML
    (tmp_path / "calib.json").write_text(
        json.dumps({"front": {"K": np.eye(3).tolist()}, "wrist": {"ee_from_cam": np.eye(4).tolist()}})
    )
    (tmp_path / "spec.toml").write_text(SPEC_TOML.replace(*typo))
    with pytest.raises(SpecError) as caught:
        load_spec(tmp_path / "spec.toml")
    message = str(caught.value)
    assert message.startswith(f"{tmp_path / 'spec.toml'}: {path}; {suggestion}"), message


def test_conflicting_spec_keys_are_rejected():
    base = {"cameras": {"a": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}}, "gripper": {"key": "g"}}
    with pytest.raises(SpecError, match=r"end_effector: gives pose and rotation_convention"):
        parse_spec({**base, "end_effector": {"pose": "p", "rotation_convention": "quat_wxyz"}})
    camera = {**base["cameras"]["a"], "depth_unit": "mm", "depth_scale": 0.001}
    with pytest.raises(SpecError, match=r"cameras.a: gives both depth_unit and depth_scale"):
        parse_spec({**base, "cameras": {"a": camera}, "end_effector": {"pose": "p"}})
    with pytest.raises(SpecError, match=r"cameras.a: is str 'x', not a table"):
        parse_spec({**base, "cameras": {"a": "x"}, "end_effector": {"pose": "p"}})


def test_a_quaternion_needs_its_order():
    """No rotation_convention is an error, not quat_xyzw: MuJoCo's wxyz would be misread silently."""
    base = {"cameras": {"a": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}}, "gripper": {"key": "g"}}
    with pytest.raises(SpecError, match=r"end_effector.rotation_convention is missing; say how rotation is stored"):
        parse_spec({**base, "end_effector": {"position": "p", "rotation": "r"}})


def test_episode_inputs_reproduce_direct_core_call(setup):
    spec, episode, fixed, ees = setup
    cams, ee = episode_inputs(spec, episode, episode.attrs)
    np.testing.assert_allclose(ee.position, np.stack([e.position for e in ees]))
    np.testing.assert_allclose(ee.rotation, np.stack([e.rotation for e in ees]), atol=1e-12)
    np.testing.assert_array_equal(ee.is_open, [True, True, False])
    front = cams["front"]
    np.testing.assert_allclose(front.camera.cam_from_world, fixed.cam_from_world)
    assert front.camera.cam_from_world.ndim == 2  # static camera detected
    np.testing.assert_array_equal(reorient(front.rgb, "flip_vertical"), episode.columns["obs/front_image"])
    scene = synthetic.Scene()
    rgb, depth = scene.render(fixed)
    out = aimbot.render_batch(front.rgb, front.depth, front.camera, ee, kind=front.kind, depth_scale=front.depth_scale)
    ref = aimbot.render_batch(np.stack([rgb] * T), np.stack([depth] * T), fixed, ee, kind="fixed")
    # the spec path (mm depth, flipped storage) gives the core's result up to depth rounding
    assert np.mean(np.any(out != ref, axis=-1)) < 0.002
    assert np.any(out != front.rgb)  # something was drawn
    wrist = cams["wrist"]
    assert wrist.camera.cam_from_world.shape == (T, 4, 4)
    for t in range(T):
        expect = synthetic.wrist_camera(ees[t], W, H).cam_from_world
        np.testing.assert_allclose(wrist.camera.cam_from_world[t], expect, atol=1e-9)


def test_spec_document_stands_alone_and_gives_the_same_inputs(setup):
    """The document a drawable dataset stores: JSON, no file or attribute left to look up, same inputs."""
    spec, episode, _, _ = setup
    doc = json.loads(json.dumps(spec_document(spec, episode.attrs, rgb_keys={"obs/front_image": "obs/front_raw"})))
    assert doc["cameras"]["wrist"]["K"] == np.asarray(episode.attrs["wrist_K"]).tolist()  # attr: inlined
    assert isinstance(doc["cameras"]["front"]["K"], list)  # file: inlined
    assert doc["cameras"]["front"]["orientation"] == "flip_vertical" and doc["cameras"]["front"]["depth_scale"] == 0.001
    assert doc["cameras"]["front"]["rgb"] == "obs/front_raw"
    stored = dict(episode.columns)
    stored["obs/front_raw"] = stored["obs/front_image"]
    again = parse_spec(doc, source="info.json")  # no base folder, no attributes
    got_cams, got_ee = episode_inputs(again, Episode(episode.index, stored, episode.task))
    want_cams, want_ee = episode_inputs(spec, episode, episode.attrs)
    for name, want in want_cams.items():
        got = got_cams[name]
        assert (got.kind, got.orientation, got.depth_scale) == (want.kind, want.orientation, want.depth_scale)
        for a, b in ((got.rgb, want.rgb), (got.depth, want.depth), (got.camera.K, want.camera.K)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(got.camera.cam_from_world, want.camera.cam_from_world)
    np.testing.assert_array_equal(got_ee.position, want_ee.position)
    np.testing.assert_array_equal(got_ee.rotation, want_ee.rotation)
    np.testing.assert_array_equal(got_ee.is_open, want_ee.is_open)


def test_frame_inputs_match_episode_inputs(setup):
    spec, episode, _, ees = setup
    views, ee = frame_inputs(spec, episode, 2, episode.attrs)
    assert set(views) == {"front", "wrist"} and views["wrist"].kind == "wrist"
    assert ee.is_open is False
    np.testing.assert_allclose(ee.position, ees[2].position)
    result = aimbot.augment(views, ee)
    assert set(result.images) == {"front", "wrist"}


@pytest.mark.parametrize("conv", ["quat_xyzw", "quat_wxyz", "axis_angle", "matrix", "euler_xyz", "euler_ZYX"])
def test_rotation_conventions_agree(conv):
    rng = np.random.default_rng(3)
    q = rng.normal(size=(4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = aimbot.quat_to_matrix(q, order="xyzw")
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_matrix(R)
    values = {
        "quat_xyzw": q,
        "quat_wxyz": q[:, [3, 0, 1, 2]],
        "axis_angle": rot.as_rotvec(),
        "matrix": R.reshape(4, 9),
        "euler_xyz": rot.as_euler("xyz"),
        "euler_ZYX": rot.as_euler("ZYX"),
    }[conv]
    ep = Episode(0, {"p": rng.normal(size=(4, 3)), "r": values, "g": np.array([0.0, 1.0, -1.0, 2.0])})
    spec = parse_spec(
        {
            "cameras": {"c": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}},
            "end_effector": {"position": "p", "rotation": "r", "rotation_convention": conv},
            "gripper": {"key": "g", "open_when": "below", "threshold": 0.5},
        }
    )
    ee = end_effector_poses(spec, ep)
    np.testing.assert_allclose(ee.rotation, R, atol=1e-9)
    np.testing.assert_array_equal(ee.is_open, [True, False, True, False])


def test_missing_column_at_runtime_names_episode_and_key(setup):
    spec, episode, _, _ = setup
    cols = dict(episode.columns)
    del cols["obs/gripper_qpos"]
    with pytest.raises(DatasetError, match=r"episode 5, key 'obs/gripper_qpos': column missing"):
        episode_inputs(spec, Episode(5, cols, attrs=episode.attrs))
    cols = dict(episode.columns)
    cols["obs/wrist_depth"] = cols["obs/wrist_depth"][:, :-2]
    with pytest.raises(DatasetError, match=r"key 'obs/wrist_depth': has shape"):
        episode_inputs(spec, Episode(0, cols, attrs=episode.attrs), episode.attrs)


def test_reorient_is_an_involution():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (2, 4, 6, 3), dtype=np.uint8)
    for o in ("none", "flip_vertical", "flip_horizontal", "rotate_180"):
        np.testing.assert_array_equal(reorient(reorient(img, o), o), img)
    np.testing.assert_array_equal(reorient(img, "rotate_180")[0], img[0, ::-1, ::-1])
    d = rng.normal(size=(2, 4, 6))
    np.testing.assert_array_equal(reorient(d, "flip_vertical", channels=False)[1], d[1, ::-1])


def test_gripper_width_from_finger_positions():
    qpos = np.array([[0.04, -0.04], [0.01, -0.012], [0.0, 0.0]])
    ep = Episode(0, {"p": np.zeros((3, 3)), "r": np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)), "q": qpos})
    data = {
        "cameras": {"c": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}},
        "end_effector": {"position": "p", "rotation": "r", "rotation_convention": "quat_xyzw"},
        "gripper": {"key": "q", "reduce": "difference", "threshold": 0.03, "width": "q", "width_reduce": "difference"},
    }
    ee = end_effector_poses(parse_spec(data), ep)
    np.testing.assert_allclose(ee.gripper_width_m, [0.08, 0.022, 0.0])
    np.testing.assert_array_equal(ee.is_open, [True, False, False])
    feats = {
        "q": FeatureInfo("float64", (3,), "numeric"),
        "p": FeatureInfo("float64", (3,), "numeric"),
        "r": FeatureInfo("float64", (4,), "numeric"),
    }
    problems = check_spec(parse_spec(data), feats)
    assert "gripper.width: 'q' has 3 values per frame; reduce 'difference' needs 2" in problems
    with pytest.raises(SpecError, match="width_reduce: 'max'"):
        parse_spec({**data, "gripper": {**data["gripper"], "width_reduce": "max"}})


def test_min_abs_gripper_rule_is_the_official_libero_open_rule():
    """``reduce = "min_abs"``, threshold 0.035: open when both finger joints have |qpos| > 0.035."""
    from aimbot.sim.obs import aimbot_libero_open_rule

    qpos = np.array([[0.039, -0.039], [0.036, -0.034], [0.02, -0.02], [0.034, -0.036]])
    ep = Episode(0, {"p": np.zeros((4, 3)), "r": np.tile([0.0, 0.0, 0.0, 1.0], (4, 1)), "q": qpos})
    data = {
        "cameras": {"c": {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c"}},
        "end_effector": {"position": "p", "rotation": "r", "rotation_convention": "quat_xyzw"},
        "gripper": {"key": "q", "reduce": "min_abs", "open_when": "above", "threshold": 0.035},
    }
    ee = end_effector_poses(parse_spec(data), ep)
    np.testing.assert_array_equal(ee.is_open, [True, False, False, False])
    np.testing.assert_array_equal(ee.is_open, aimbot_libero_open_rule({"robot0_gripper_qpos": qpos}))


@pytest.mark.parametrize(
    ("entry", "scale"),
    [({"depth_unit": "m"}, None), ({"depth_unit": "mm"}, 0.001), ({"depth_unit": "cm"}, 0.01),
     ({"depth_unit": "100um"}, 1e-4), ({"depth_unit": "0.1mm"}, 1e-4), ({"depth_unit": "250 µm"}, 2.5e-4),
     ({"depth_scale": 0.0001}, 1e-4), ({}, None)],
)  # fmt: skip
def test_depth_units_per_camera(entry, scale):
    camera = {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c", **entry}
    spec = parse_spec({"cameras": {"a": camera}, "end_effector": {"pose": "p"}, "gripper": {"key": "g"}})
    assert spec.cameras["a"].depth_scale == pytest.approx(scale)


@pytest.mark.parametrize(
    ("entry", "message"),
    [({"depth_unit": "furlong"}, "depth_unit: 'furlong' is not a depth unit"),
     ({"depth_unit": "-1mm"}, "depth_unit: '-1mm' is not a depth unit"),
     ({"depth_scale": -0.001}, "depth_scale: -0.001 is not metres per unit > 0"),
     ({"depth_scale": "0.001"}, "depth_scale: '0.001' is not metres per unit > 0")],
)  # fmt: skip
def test_bad_depth_units_name_the_entry(entry, message):
    camera = {"rgb": "x", "depth": "d", "K": "k", "cam_from_world": "c", **entry}
    with pytest.raises(SpecError, match=re.escape(message)):
        parse_spec({"cameras": {"a": camera}, "end_effector": {"pose": "p"}, "gripper": {"key": "g"}})


def test_a_tenth_of_a_millimetre_depth_draws_as_millimetres(setup):
    """A D405's 100 um counts with depth_unit = "100um" give the cues of the same depth in mm."""
    spec, episode, _, _ = setup
    tenth = Episode(episode.index, dict(episode.columns), episode.task, episode.attrs)
    tenth.columns["obs/front_depth"] = episode.columns["obs/front_depth"] * np.uint16(10)
    document = spec_document(spec, episode.attrs)
    document["cameras"]["front"]["depth_scale"] = 0.0001
    document["cameras"]["front"]["depth"] = "obs/front_depth"
    counted = parse_spec(document)
    assert counted.cameras["front"].depth_scale == 0.0001
    want, ee = episode_inputs(spec, episode, episode.attrs)
    got, _ = episode_inputs(counted, tenth, episode.attrs)
    drawn = [aimbot.render_batch(c["front"].rgb, c["front"].depth, c["front"].camera, ee, kind="fixed",
                                 depth_scale=c["front"].depth_scale) for c in (want, got)]  # fmt: skip
    np.testing.assert_array_equal(drawn[1], drawn[0])
