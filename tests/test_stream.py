"""aimbot.ViewDrawer: one view's cue from raw arrays in one compiled call draws what Camera + EndEffector +
shooting_line / reticle draw, and raises their errors word for word, whether the compiled call or the general path
takes the input."""

from __future__ import annotations

import numpy as np
import pytest

import aimbot
from aimbot import PRESETS, synthetic
from aimbot.kernels import Refused
from aimbot.stream import ViewDrawer, _stream_view

CORE = {"fixed": aimbot.shooting_line, "wrist": aimbot.reticle}
CORE_INPLACE = {"fixed": aimbot.shooting_line_inplace, "wrist": aimbot.reticle_inplace}


def raw(rgb, depth, camera, ee, order="xyzw"):
    """The arrays a stream holds for one view: writable, C-contiguous copies (the quaternion in ``order``)."""
    quat = np.array(ee.quat if ee.quat_order == order else np.roll(ee.quat, 1 if order == "wxyz" else -1))
    return [np.array(rgb), np.array(depth, dtype=np.float32), np.array(camera.K), np.array(camera.cam_from_world),
            np.array(ee.position), quat, bool(ee.is_open)]  # fmt: skip


def outcome(function, *args, **kwargs):
    """What a call gives: its image, or its exception's type and message."""
    try:
        return function(*args, **kwargs)
    except Exception as error:  # noqa: BLE001 - compared, not handled
        return type(error), str(error)


def reference(kind, style, order, rgb, depth, K, pose, position, quat, is_open, inplace=False, **options):  # noqa: N803
    """The same view drawn by building the objects and calling the single-view function (the documented equivalent)."""
    image = aimbot.draw.check_rgb(rgb)
    camera = aimbot.Camera(K, pose, image.shape[1], image.shape[0])
    width = options.pop("gripper_width_m", None)
    ee = aimbot.EndEffector(position, quat, is_open, order, width)
    function = CORE_INPLACE[kind] if inplace else CORE[kind]
    result = function(rgb, depth, camera, ee, style=style, **options)
    return rgb if inplace else result


def same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return type(a) is type(b) and a.dtype == b.dtype and np.array_equal(a, b)
    return a == b


@pytest.fixture(scope="module")
def views(fixed_view, wrist_view, ee_open):
    closed = synthetic.gripper_pose(is_open=False)
    return {"fixed": (*fixed_view, ee_open), "wrist": (*wrist_view, ee_open), "closed": (*fixed_view, closed)}


@pytest.mark.parametrize("style", sorted(PRESETS))
@pytest.mark.parametrize("order", ["xyzw", "wxyz"])
def test_draws_the_pixels_of_the_single_view_functions(views, style, order):
    """Every preset, both view kinds, open and closed, both quaternion orders, new image and in place."""
    for name, (rgb, depth, camera, ee) in views.items():
        kind = "wrist" if name == "wrist" else "fixed"
        arrays = raw(rgb, depth, camera, ee, order)
        options = {"gripper_width_m": 0.04} if PRESETS[style].grasp is not None else {}
        drawer = ViewDrawer(kind=kind, style=style, quat_order=order)
        expected = reference(kind, style, order, *arrays, **options)
        before = [a.copy() if isinstance(a, np.ndarray) else a for a in arrays]
        drawn = drawer.draw(*arrays, **options)
        assert drawn.dtype == np.uint8 and drawn.flags.c_contiguous
        assert np.array_equal(drawn, expected), (name, style, order)
        assert all(same(a, b) for a, b in zip(arrays, before, strict=True)), "an input was modified"
        assert not np.array_equal(drawn, rgb) or name == "closed", "no cue drawn"
        scratch = arrays[0].copy()
        assert drawer.draw(scratch, *arrays[1:], inplace=True, **options) is scratch
        assert np.array_equal(scratch, expected)


def test_the_compiled_call_draws_stream_arrays(views, monkeypatch):
    """Arrays in the stream's layout never reach the general path (else the speed would be the objects' path)."""

    def general(*args, **kwargs):
        raise AssertionError("the general path ran")

    monkeypatch.setattr(ViewDrawer, "_draw_general", general)
    rgb, depth, camera, ee = views["fixed"]
    arrays = raw(rgb, depth, camera, ee)
    drawer = ViewDrawer(kind="fixed", quat_order="xyzw")
    assert np.array_equal(drawer.draw(*arrays), aimbot.shooting_line(rgb, depth, camera, ee))
    assert np.array_equal(drawer.draw(*arrays[:6], np.True_), aimbot.shooting_line(rgb, depth, camera, ee))
    read_only = arrays[0].copy()
    read_only.setflags(write=False)  # a new image copies it: the compiled call draws on the copy
    assert np.array_equal(drawer.draw(read_only, *arrays[1:]), aimbot.shooting_line(rgb, depth, camera, ee))
    drawer.draw(arrays[0], *arrays[1:], inplace=True)


def test_other_layouts_take_the_general_path_without_compiling(views):
    """Read-only, strided, float32 or listed inputs are refused by the compiled call (nothing new compiles) and
    drawn by the general path alike."""
    rgb, depth, camera, ee = views["wrist"]
    arrays = raw(rgb, depth, camera, ee)
    drawer = ViewDrawer(kind="wrist", quat_order="xyzw")
    expected = drawer.draw(*arrays)
    signatures = len(_stream_view.signatures)
    read_only = [a.copy() for a in arrays[:6]]
    for a in read_only:
        a.setflags(write=False)
    variants = {
        "read-only": [*read_only, True],
        "strided depth": [arrays[0], np.asfortranarray(arrays[1]), *arrays[2:]],
        "float32 K": [arrays[0], arrays[1], arrays[2].astype(np.float32), *arrays[3:]],
        "lists": [arrays[0], arrays[1], arrays[2].tolist(), arrays[3].tolist(), list(arrays[4]), list(arrays[5]), True],
        "int is_open": [*arrays[:6], 1],
        "big-endian depth": [arrays[0], arrays[1].astype(">f4"), *arrays[2:]],
    }
    for name, variant in variants.items():
        assert np.array_equal(drawer.draw(*variant), expected), name
    assert len(_stream_view.signatures) == signatures
    with pytest.raises(Refused):
        _stream_view(1, arrays[0], *read_only[1:6], False, np.zeros(1), True, 10)


def bad_inputs(arrays):
    """(name, arrays) pairs each with one input broken the way tests/test_inputs.py breaks them."""
    rgb, depth, K, pose, position, quat, is_open = arrays  # noqa: N806
    cases = []

    def case(name, index, value):
        broken = list(arrays)
        broken[index] = value
        cases.append((name, broken))

    for name, value in [
        ("K NaN", np.where(np.eye(3) == 1, np.nan, K)),
        ("K inf", K + np.array([[np.inf, 0, 0], [0, 0, 0], [0, 0, 0]])),
        ("focal 0", K * np.diag([0.0, 1.0, 1.0])),
        ("focal negative", K * np.diag([1.0, -1.0, 1.0])),
        ("K last row", K + np.array([[0, 0, 0], [0, 0, 0], [0.1, 0, 0]])),
        ("K lower", K + np.array([[0, 0, 0], [1.0, 0, 0], [0, 0, 0]])),
        ("K shape", K[:2]),
        ("K 4x4", np.eye(4)),
        ("K strings", np.array([["a"] * 3] * 3)),
        ("K None", None),
    ]:
        case(name, 2, value)
    scaled = pose.copy()
    scaled[:3, :3] *= 1.1
    mirrored = pose.copy()
    mirrored[:3, 0] *= -1
    last_row = pose.copy()
    last_row[3, 0] = 0.5
    for name, value in [
        ("pose NaN", np.full((4, 4), np.nan)),
        ("pose scaled", scaled),
        ("pose mirrored", mirrored),
        ("pose last row", last_row),
        ("pose 3x4", pose[:3]),
        ("pose frames", np.stack([pose, pose])),
    ]:
        case(name, 3, value)
    for name, value in [
        ("position NaN", np.array([np.nan, 0, 0])),
        ("position shape", position[:2]),
        ("position frames", position[None]),
        ("position bool", np.array([True, False, True])),
    ]:
        case(name, 4, value)
    for name, value in [
        ("quat zero", np.zeros(4)),
        ("quat NaN", np.array([np.nan, 0, 0, 1.0])),
        ("quat inf", np.array([np.inf, 0, 0, 1.0])),
        ("quat shape", quat[:3]),
        ("quat huge", quat * 1e300),
    ]:
        case(name, 5, value)
    for name, value in [("is_open None", None), ("is_open str", "open"), ("is_open float", 0.5),
                        ("is_open array", np.array([True, False]))]:  # fmt: skip
        case(name, 6, value)
    for name, value in [
        ("rgb float", rgb.astype(np.float32)),
        ("rgb gray", rgb[..., 0].copy()),
        ("rgb RGBA", np.concatenate([rgb, rgb[..., :1]], axis=-1)),
        ("rgb empty", rgb[:0].copy()),
        ("rgb list", rgb[:2, :2].tolist()),
    ]:
        case(name, 0, value)
    for name, value in [
        ("depth shape", depth[1:].copy()),
        ("depth transposed", depth.T.copy()),
        ("depth uint16", (depth * 1000).astype(np.uint16)),
        ("depth strings", np.full(depth.shape, "x")),
        ("depth 3d", np.stack([depth, depth])),
    ]:
        case(name, 1, value)
    return cases


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_bad_input_raises_the_errors_of_the_objects_word_for_word(views, kind):
    rgb, depth, camera, ee = views[kind]
    arrays = raw(rgb, depth, camera, ee)
    drawer = ViewDrawer(kind=kind, quat_order="xyzw")
    for name, broken in bad_inputs(arrays):
        expected = outcome(reference, kind, None, "xyzw", *broken)
        got = outcome(drawer.draw, *broken)
        assert same(got, expected), (name, got if not isinstance(got, np.ndarray) else "an image", expected)
    read_only = arrays[0].copy()
    read_only.setflags(write=False)
    expected = outcome(reference, kind, None, "xyzw", read_only, *arrays[1:], inplace=True)
    assert isinstance(expected, tuple) and "read-only" in expected[1]
    assert outcome(drawer.draw, read_only, *arrays[1:], inplace=True) == expected
    assert outcome(drawer.draw, *arrays, inplace=1) == outcome(
        aimbot.render_batch, arrays[0][None], arrays[1][None], camera, ee.frame(0), inplace=1
    )


def test_random_inputs_agree_with_the_objects(views):
    """Random poses, cameras and perturbations (finite or not, rigid or not): the drawer and the objects' path give
    the same image or the same error."""
    rng = np.random.default_rng(21)
    rgb, depth, camera, ee = views["fixed"]
    arrays = raw(rgb, depth, camera, ee)
    drawers = {(kind, order): ViewDrawer(kind=kind, quat_order=order) for kind in CORE for order in ("xyzw", "wxyz")}
    outcomes = set()
    for _ in range(150):
        kind, order = ("fixed", "wrist")[rng.integers(2)], ("xyzw", "wxyz")[rng.integers(2)]
        case = [a.copy() if isinstance(a, np.ndarray) else a for a in arrays]
        case[4] = case[4] + rng.normal(scale=0.05, size=3)
        case[5] = case[5] + rng.normal(scale=0.3, size=4)
        case[6] = bool(rng.integers(2))
        broken = rng.integers(8)
        if broken == 1:
            case[3][:3, :3] += rng.normal(scale=1e-4, size=(3, 3))  # at the rigidity tolerance
        elif broken == 2:
            case[2][rng.integers(2), rng.integers(3)] = rng.choice([np.nan, 0.0, -1.0, 1e-300])
        elif broken == 3:
            case[5][rng.integers(4)] = rng.choice([np.nan, np.inf, 1e300, 1e-300])
        elif broken == 4:
            case[5] = np.zeros(4)
        expected = outcome(reference, kind, None, order, *case)
        got = outcome(drawers[kind, order].draw, *case)
        assert same(got, expected), (got if not isinstance(got, np.ndarray) else "an image", expected)
        outcomes.add("image" if isinstance(expected, np.ndarray) else expected[1].split(":")[0])
    assert {"image", "K", "quat", "cam_from_world"} <= outcomes  # the cases reach the checks


def test_options_are_checked_when_the_drawer_is_made():
    with pytest.raises(aimbot.InputError, match="^quat_order: is 'xyz'; use"):
        ViewDrawer(kind="fixed", quat_order="xyz")
    with pytest.raises(aimbot.InputError, match="^kind: is 'side'; use"):
        ViewDrawer(kind="side", quat_order="xyzw")
    with pytest.raises(aimbot.InputError, match="^style: "):
        ViewDrawer(kind="fixed", style=3, quat_order="xyzw")
    with pytest.raises(TypeError):
        ViewDrawer(kind="fixed")  # no quaternion order is assumed
    assert repr(ViewDrawer(kind="wrist", style="bullseye", quat_order="wxyz")) == (
        "ViewDrawer(kind='wrist', style='bullseye', quat_order='wxyz')"
    )
