"""Property-based tests (hypothesis) over every public function of the core and every input class.

Properties, for every generated input (shapes, dtypes, byte orders, layouts, read-only flags, poses, styles,
and wrong types and values):
- a call returns, or raises an ``aimbot.InputError`` (a ``ValueError``; its ``InputTypeError`` flavour is also a
  ``TypeError``) whose message starts with the argument's name; nothing else escapes;
- the caller's arrays are never modified (values, dtype, layout or flags), the in-place variants' image aside;
- the depth's byte order never changes a result;
and the same outputs come from 8 threads at once as from one.

Inputs are drawn from seeds (arrays made by NumPy from a drawn seed), so the example counts below stay cheap:
about 10,000 generated inputs in all, run with a fixed seed (``derandomize``) so CI is reproducible.
"""

from __future__ import annotations

import re
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import aimbot
from aimbot import PRESETS, Camera, EndEffector, InputError, View

FUZZ = settings(derandomize=True, deadline=None, suppress_health_check=list(HealthCheck), database=None)
NAMED = re.compile(r"^[\w\[\]'./]+: ")

# -- inputs -------------------------------------------------------------------------------------------------


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return aimbot.quat_to_matrix(q / np.linalg.norm(q))


def camera_arrays(rng: np.random.Generator, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """K and cam_from_world of a camera 0.3-1.5 m from the origin looking roughly at it."""
    f = rng.uniform(2, 40)
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    forward, up = rng.normal(size=3), rng.normal(size=3)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    rotation = np.stack([right, np.cross(forward, right), forward])  # rows: camera axes in the world
    eye = -forward * rng.uniform(0.3, 1.5)  # looking at the origin
    pose = np.eye(4)
    pose[:3, :3], pose[:3, 3] = rotation, -rotation @ eye
    return K, pose


DEPTH_VARIANTS = ["float32", ">f4", "float64", ">f8", "float16", "longdouble", "fortran", "strided", "read-only",
                  "trailing-1", "uint16", ">u2", "int32"]  # fmt: skip
BAD_DEPTH = ["complex64", "bool", "text", "3-d", "transposed", "none", "object"]
BAD_VALUES = [
    None,
    "text",
    b"bytes",
    1 + 2j,
    [1, "a"],
    float("nan"),
    -1,
    0,
    True,
    object(),
    np.float64("inf"),
    [[1, 2], [3]],
]


def make_depth(rng: np.random.Generator, height: int, width: int, frames: int | None, variant: str):
    """Depth in metres (or millimetres for the integer variants) with holes, in the requested form."""
    shape = (height, width) if frames is None else (frames, height, width)
    metres = rng.uniform(0.05, 2.5, size=shape).astype(np.float32)
    metres[rng.random(shape) < 0.1] = np.nan
    metres[rng.random(shape) < 0.05] = 0.0
    if variant in ("uint16", ">u2", "int32"):
        return np.nan_to_num(metres * 1000).astype(np.dtype(variant if variant != "int32" else np.int32)), 0.001
    forms = {
        "float32": lambda: metres,
        ">f4": lambda: metres.astype(">f4"),
        "float64": lambda: metres.astype(np.float64),
        ">f8": lambda: metres.astype(">f8"),
        "float16": lambda: metres.astype(np.float16),
        "longdouble": lambda: metres.astype(np.longdouble),
        "fortran": lambda: np.asfortranarray(metres),
        "strided": lambda: np.repeat(metres, 2, axis=-1)[..., ::2],
        "read-only": lambda: _read_only(metres),
        "trailing-1": lambda: metres[..., None],
        "complex64": lambda: metres.astype(np.complex64),
        "bool": lambda: metres > 1,
        "text": lambda: "depth.npy",
        "3-d": lambda: np.stack([metres, metres], axis=-1),
        "transposed": lambda: np.swapaxes(metres, -1, -2) if height != width else metres[..., :-1],
        "none": lambda: None,
        "object": lambda: metres.astype(object),
    }
    return forms[variant](), None


def _read_only(array: np.ndarray) -> np.ndarray:
    array = array.copy()
    array.setflags(write=False)
    return array


def snapshot(value):
    """What must not change about a caller's argument."""
    if isinstance(value, np.ndarray):
        return (value.tobytes(), value.dtype.str, value.shape, value.strides, value.flags.writeable)
    if isinstance(value, dict):
        return {key: snapshot(v) for key, v in value.items()}
    if isinstance(value, View):
        return (snapshot(value.rgb), snapshot(value.depth))
    return None


def same_bytes(a, b) -> bool:
    if isinstance(a, tuple) and len(a) == 5 and isinstance(a[0], bytes):
        return a == b
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_bytes(a[k], b[k]) for k in a)
    return a == b


def call_checked(function, *args, drawn_into=None, **kwargs):
    """Call; return the result or the InputError; fail on anything else, or when an argument changed (other
    than ``drawn_into``, the image of an in-place variant)."""
    before = [snapshot(a) for a in args] + [snapshot(v) for v in kwargs.values()]
    try:
        result = function(*args, **kwargs)
    except InputError as error:
        assert NAMED.match(str(error)), f"{function.__name__}: message does not name the argument: {error}"
        result = error
    after = [snapshot(a) for a in args] + [snapshot(v) for v in kwargs.values()]
    for index, (old, new) in enumerate(zip(before, after, strict=True)):
        if index < len(args) and args[index] is drawn_into and drawn_into is not None:
            continue
        assert same_bytes(old, new), f"{function.__name__} modified argument {index}"
    return result


def outputs_equal(a, b) -> bool:
    """Results of two calls are the same (images, traces, batches, errors)."""
    if isinstance(a, InputError) or isinstance(b, InputError):
        return type(a) is type(b) and str(a) == str(b)
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if isinstance(a, aimbot.Trace):
        return (a.start_visible, a.last_visible) == (b.start_visible, b.last_visible) and np.array_equal(
            a.visible, b.visible
        ) and np.array_equal(a.ray, b.ray, equal_nan=True)  # fmt: skip
    if isinstance(a, aimbot.TraceBatch):
        return all(outputs_equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    if isinstance(a, aimbot.Augmented):
        return a.errors == b.errors and all(outputs_equal(a.images[k], b.images[k]) for k in a.images)
    return a == b


def swapped(depth):
    """The same depth values in the other byte order (None when the dtype has none)."""
    if not isinstance(depth, np.ndarray) or depth.dtype.byteorder == "|" or depth.dtype.kind not in "fiu":
        return None
    return depth.astype(depth.dtype.newbyteorder("S"))


STYLES = st.one_of(
    st.sampled_from(list(PRESETS)),
    st.sampled_from(list(PRESETS.values())),
    st.none(),
    st.sampled_from(["nope", 3, 2.5, {"name": "default"}]),
)


BROKEN_POSE = [None] * 6 + ["position", "quat", "is_open"]
QUAT_SCALES = [1.0, 1.0, 1e200, 1e-200, 1e-13, 1e154]
BAD_POSE_VALUES = BAD_VALUES + [np.zeros(4), np.full(3, np.nan), "false", np.zeros((2, 2))]


def pose_inputs(rng: np.random.Generator, broken: str | None):
    """EE position, quaternion (of any finite scale), open state as raw arrays; ``broken`` one made wrong."""
    position = rng.normal(scale=0.2, size=3)
    quat = rng.normal(size=4) * QUAT_SCALES[rng.integers(len(QUAT_SCALES))]
    is_open = bool(rng.integers(2))
    bad = BAD_POSE_VALUES[rng.integers(len(BAD_POSE_VALUES))]
    return tuple(bad if broken == name else value for name, value in
                 (("position", position), ("quat", quat), ("is_open", is_open)))  # fmt: skip


# -- single views -------------------------------------------------------------------------------------------

SINGLE = {
    "shooting_line": aimbot.shooting_line,
    "reticle": aimbot.reticle,
    "shooting_line_inplace": aimbot.shooting_line_inplace,
    "reticle_inplace": aimbot.reticle_inplace,
    "trace": aimbot.trace,
}


@given(
    function=st.sampled_from(list(SINGLE)),
    seed=st.integers(0, 2**32 - 1),
    depth_variant=st.sampled_from(DEPTH_VARIANTS + BAD_DEPTH),
    broken=st.sampled_from(BROKEN_POSE),
    style=STYLES,
    swap_arguments=st.sampled_from([False] * 9 + [True]),
)
@settings(FUZZ, max_examples=3500)
def test_single_view_functions(function, seed, depth_variant, broken, style, swap_arguments):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(4, 24)), int(rng.integers(4, 24))
    pose = pose_inputs(rng, broken)
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    depth, scale = make_depth(rng, height, width, None, depth_variant)
    K, cam_from_world = camera_arrays(rng, width, height)

    def run(depth):
        camera = call_checked(Camera, K, cam_from_world, width, height)
        ee = call_checked(EndEffector, *pose, "xyzw")
        if isinstance(ee, InputError):
            return ee
        if swap_arguments:
            camera, ee = ee, camera
        if function == "trace":
            return call_checked(aimbot.trace, depth, camera, ee, kind=rng_kind, depth_scale=scale)
        image = rgb.copy() if function.endswith("inplace") else rgb
        drawn_into = image if function.endswith("inplace") else None
        result = call_checked(
            SINGLE[function], image, depth, camera, ee, style=style, depth_scale=scale, drawn_into=drawn_into
        )
        return image if function.endswith("inplace") and not isinstance(result, InputError) else result

    rng_kind = "wrist" if seed % 2 else "fixed"
    result = run(depth)
    other = swapped(depth)
    if other is not None:
        assert outputs_equal(run(other), result), "byte order changed the result"


# -- batches ------------------------------------------------------------------------------------------------


@given(
    function=st.sampled_from(["trace_batch", "render_batch"]),
    seed=st.integers(0, 2**32 - 1),
    frames=st.integers(1, 3),
    moving=st.booleans(),
    depth_variant=st.sampled_from(DEPTH_VARIANTS + BAD_DEPTH),
    kind=st.sampled_from(["fixed", "wrist", "both"]),
    style=STYLES,
    inplace=st.booleans(),
)
@settings(FUZZ, max_examples=1500)
def test_batch_functions(function, seed, frames, moving, depth_variant, kind, style, inplace):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(4, 16)), int(rng.integers(4, 16))
    rgb = rng.integers(0, 256, size=(frames, height, width, 3), dtype=np.uint8)
    depth, scale = make_depth(rng, height, width, frames, depth_variant)
    K, pose = camera_arrays(rng, width, height)
    poses = np.stack([camera_arrays(rng, width, height)[1] for _ in range(frames)]) if moving else pose
    q = rng.normal(size=(frames, 4))
    ee = EndEffector(rng.normal(scale=0.2, size=(frames, 3)), q, rng.integers(2, size=frames).astype(bool), "xyzw")
    camera = Camera(K, poses, width, height)

    def run(depth):
        if function == "trace_batch":
            return call_checked(aimbot.trace_batch, depth, camera, ee, kind=kind, depth_scale=scale)
        images = rgb.copy() if inplace else rgb
        out = call_checked(aimbot.render_batch, images, depth, camera, ee, kind=kind, style=style, depth_scale=scale,
                           inplace=inplace, drawn_into=images if inplace else None)  # fmt: skip
        if not isinstance(out, InputError):
            assert (out is images) == inplace
        return out

    result = run(depth)
    other = swapped(depth)
    if other is not None:
        assert outputs_equal(run(other), result), "byte order changed the result"


# -- augment ------------------------------------------------------------------------------------------------


@given(
    seed=st.integers(0, 2**32 - 1),
    variants=st.lists(st.sampled_from(DEPTH_VARIANTS + BAD_DEPTH), min_size=1, max_size=3),
    kinds=st.lists(st.sampled_from(["fixed", "wrist"]), min_size=3, max_size=3),
    style=STYLES,
    strict=st.booleans(),
    bad_rgb=st.sampled_from([None] * 6 + ["float", "gray", "text", "wrong-size"]),
)
@settings(FUZZ, max_examples=1200)
def test_augment(seed, variants, kinds, style, strict, bad_rgb):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(4, 16)), int(rng.integers(4, 16))
    views = {}
    for index, variant in enumerate(variants):
        rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
        if bad_rgb and index == 0:
            rgb = {"float": rgb / 255.0, "gray": rgb[..., 0], "text": "rgb.png", "wrong-size": rgb[1:]}[bad_rgb]
        depth, scale = make_depth(rng, height, width, None, variant)
        K, pose = camera_arrays(rng, width, height)
        views[f"v{index}"] = View(rgb, depth, Camera(K, pose, width, height), kinds[index], scale)
    ee = EndEffector(rng.normal(scale=0.2, size=3), rng.normal(size=4), bool(rng.integers(2)), "xyzw")
    result = call_checked(aimbot.augment, views, ee, style=style, strict=strict)
    if isinstance(result, InputError):
        assert strict or str(result).startswith("style")
        return
    assert set(result.images) == set(views)
    for name, error in result.errors.items():
        assert NAMED.match(error)
        assert result.traces[name] is None and result.images[name] is views[name].rgb or np.array_equal(
            result.images[name], np.asarray(views[name].rgb)
        )  # fmt: skip
    if any(v in BAD_DEPTH for v in variants) or bad_rgb:
        assert strict is False and result.errors


# -- constructors, geometry and drawing ---------------------------------------------------------------------

ANY_VALUE = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.sampled_from([np.int64(5), np.float32(0.5), np.uint8(200), np.bool_(True), np.int64(-3)]),
    st.booleans(),
    st.text(max_size=4),
    st.none(),
    st.lists(st.floats(-10, 10), max_size=5),
    st.sampled_from(BAD_VALUES),
    st.sampled_from(
        [
            np.eye(3),
            np.eye(4),
            np.zeros(4),
            np.ones(3, ">f8"),
            np.eye(4, dtype=np.float32),
            np.eye(3, dtype=np.complex64),
            np.array(["a", "b", "c"]),
        ]
    ),  # fmt: skip
)

STYLE_FIELDS = ["line_width_px", "dot_radius_px", "reticle_width_px", "reticle_center_radius_px",
                "reticle_min_length_px", "reticle_max_length_px", "max_surface_distance_m", "fixed_length_px",
                "reticle_shape", "rotate_with_roll", "reference_size_px", "grasp", "jitter", "trace", "name",
                "line_open", "roll_angle", "reticle_distance", "reticle_gap_divisor",
                "reticle_center_sizes"]  # fmt: skip
CONFIG_FIELDS = ["step_m", "tolerance", "max_distance_m", "depth_epsilon_m", "ee_occlusion_slack_m",
                 "wrist_ee_occlusion_slack_m", "holes", "pointing_axis", "wrist_step_m", "wrist_tolerance",
                 "occlusion_patch_px", "rules"]  # fmt: skip


def constructors():
    rot = lambda v: aimbot.euler_to_matrix(v) if isinstance(v, np.ndarray) and v.shape == (3,) else v  # noqa: E731
    return {
        "Camera": lambda a, b, c, d: Camera(a, b, c, d),
        "Camera.look_at": lambda a, b, c, d: Camera.look_at(np.eye(3) * 10 + np.diag([0, 0, -9]), a, b, 8, 8),
        "Camera.from_pose6": lambda a, b, c, d: Camera.from_pose6(np.diag([10.0, 10, 1]), a, 8, 8, degrees=b),
        "EndEffector": lambda a, b, c, d: EndEffector(a, b, c, "xyzw"),
        "EndEffector(order)": lambda a, b, c, d: EndEffector(np.zeros(3), [0, 0, 0, 1], True, quat_order=a),
        "EndEffector.from_matrix": lambda a, b, c, d: EndEffector.from_matrix(a, b),
        "EndEffector.from_euler": lambda a, b, c, d: EndEffector.from_euler(a, b, c),
        "EndEffector.from_axis_angle": lambda a, b, c, d: EndEffector.from_axis_angle(a, b, c, gripper_width_m=d),
        "Style": lambda a, b, c, d: aimbot.Style(**{STYLE_FIELDS[int(abs(hash(str(c)))) % len(STYLE_FIELDS)]: a}),
        "TraceConfig": lambda a, b, c, d: aimbot.TraceConfig(
            **{CONFIG_FIELDS[int(abs(hash(str(c)))) % len(CONFIG_FIELDS)]: a}
        ),
        "Jitter": lambda a, b, c, d: aimbot.Jitter(a, b, c),
        "GraspSense": lambda a, b, c, d: aimbot.GraspSense(a),
        "CenterDotSizes": lambda a, b, c, d: aimbot.CenterDotSizes(a, b, c, d),
        "Color": lambda a, b, c, d: aimbot.Color(a, b, c),
        "Color.from_hex": lambda a, b, c, d: aimbot.Color.from_hex(a),
        "Style.resolve": lambda a, b, c, d: aimbot.Style.resolve(a),
        "Style.scaled": lambda a, b, c, d: aimbot.DEFAULT_STYLE.scaled(a),
        "quat_to_matrix": lambda a, b, c, d: aimbot.quat_to_matrix(a),
        "matrix_to_quat": lambda a, b, c, d: aimbot.matrix_to_quat(rot(a)),
        "euler_to_matrix": lambda a, b, c, d: aimbot.euler_to_matrix(a, b if isinstance(b, str) else "xyz"),
        "axis_angle_to_matrix": lambda a, b, c, d: aimbot.axis_angle_to_matrix(a),
        "invert_rigid": lambda a, b, c, d: aimbot.invert_rigid(a),
        "rigid_transform": lambda a, b, c, d: aimbot.rigid_transform(a, b),
        "intrinsics_from_fov": lambda a, b, c, d: aimbot.intrinsics_from_fov(a, 8, 8),
        "metric_depth": lambda a, b, c, d: aimbot.metric_depth(a, depth_scale=d),
        "View": lambda a, b, c, d: View(np.zeros((2, 2, 3), np.uint8), np.ones((2, 2)), a, b),
        "TraceConfig.slack_m": lambda a, b, c, d: aimbot.TraceConfig().slack_m(a),
        "TraceConfig.step_for": lambda a, b, c, d: aimbot.TraceConfig(wrist_step_m=0.003).step_for(a),
    }


CONSTRUCTORS = constructors()


@given(
    name=st.sampled_from(list(CONSTRUCTORS)),
    a=ANY_VALUE,
    b=ANY_VALUE,
    c=ANY_VALUE,
    d=ANY_VALUE,
)
@settings(FUZZ, max_examples=2500)
def test_constructors_and_geometry_raise_only_input_errors(name, a, b, c, d):
    call_checked(CONSTRUCTORS[name], a, b, c, d)


@given(
    primitive=st.sampled_from(["draw_line", "draw_disc", "draw_circle"]),
    seed=st.integers(0, 2**32 - 1),
    image_form=st.sampled_from(["ok"] * 6 + ["read-only", "2-d", "float64", "4-channel", "list", "strided"]),
    scale=st.sampled_from([1.0, 10.0, 1e6, 1e12, 9.3e18, 1e300, float("nan")]),
    size=st.one_of(st.floats(-5, 20), st.sampled_from([0.0, 1e30, float("inf"), "2", None])),
    color=st.sampled_from([(255, 0, 0), (0.5, 128.2, 255.0), (256, 0, 0), (-1, 0, 0), (1, 2), "red"]),
)
@settings(FUZZ, max_examples=1500)
def test_draw_primitives(primitive, seed, image_form, scale, size, color):
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 256, size=(12, 17, 3), dtype=np.uint8)
    image = {
        "ok": lambda: image,
        "read-only": lambda: _read_only(image),
        "2-d": lambda: image[..., 0].copy(),
        "float64": lambda: image / 255.0,
        "4-channel": lambda: np.concatenate([image, image[..., :1]], axis=-1),
        "list": lambda: image.tolist(),
        "strided": lambda: np.repeat(image, 2, axis=1)[:, ::2],
    }[image_form]()
    p, q = rng.normal(scale=scale, size=2), rng.normal(scale=scale, size=2)
    function = getattr(aimbot, primitive)
    args = {"draw_line": (p, q, size, color), "draw_disc": (p, size, color), "draw_circle": (p, size, size, color)}
    before = snapshot(image)
    try:
        function(image, *args[primitive])
    except InputError as error:
        assert NAMED.match(str(error)), str(error)
        assert same_bytes(snapshot(image), before)


# -- threads ------------------------------------------------------------------------------------------------


def test_eight_threads_give_the_serial_results():
    rng = np.random.default_rng(7)
    cases = []
    for index in range(48):
        height, width = int(rng.integers(8, 40)), int(rng.integers(8, 40))
        rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
        depth, scale = make_depth(rng, height, width, None, DEPTH_VARIANTS[index % len(DEPTH_VARIANTS)])
        K, pose = camera_arrays(rng, width, height)
        position, quat = rng.normal(scale=0.1, size=3), rng.normal(size=4)
        style = list(PRESETS)[index % len(PRESETS)]
        cases.append((rgb, depth, scale, K, pose, position, quat, style, index % 3))

    def run(case):
        rgb, depth, scale, K, pose, position, quat, style, which = case
        height, width = rgb.shape[:2]
        camera = Camera(K, pose, width, height)
        ee = EndEffector(position, quat, bool(which % 2), "xyzw", gripper_width_m=0.01 * (which % 2))
        if which == 0:
            return aimbot.shooting_line(rgb, depth, camera, ee, style=style, depth_scale=scale)
        if which == 1:
            return aimbot.reticle(rgb, depth, camera, ee, style=style, depth_scale=scale)
        return aimbot.trace(depth, camera, ee, depth_scale=scale)

    serial = [run(case) for case in cases]
    barrier = threading.Barrier(8)

    def run_all(offset):
        barrier.wait()  # all eight start together
        return [run(cases[(i + offset) % len(cases)]) for i in range(len(cases))]

    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(run_all, range(8)))
    for offset, outputs in enumerate(results):
        for i, output in enumerate(outputs):
            assert outputs_equal(output, serial[(i + offset) % len(cases)])
