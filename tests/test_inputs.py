"""Every public entry point on odd but valid input (styles by name, byte orders, dtypes, layouts) and on wrong
input (types, values): the same result as the canonical input, or an InputError naming the argument."""

import numpy as np
import pytest

import aimbot
from aimbot import (
    PRESETS,
    Camera,
    EndEffector,
    InputError,
    Jitter,
    Style,
    TraceConfig,
    View,
    augment,
    draw_circle,
    draw_disc,
    draw_line,
    render_batch,
    reticle,
    reticle_inplace,
    shooting_line,
    shooting_line_inplace,
    trace,
    trace_batch,
)
from aimbot.errors import InputTypeError

SINGLE_VIEW = [shooting_line, reticle, shooting_line_inplace, reticle_inplace]


def batch_of(ee, frames=2):
    return EndEffector(
        np.tile(ee.position, (frames, 1)), np.tile(ee.quat, (frames, 1)), np.full(frames, ee.is_open), "xyzw"
    )


def big_endian(array):
    return array.astype(array.dtype.newbyteorder(">"))


def read_only(array):
    array = array.copy()
    array.setflags(write=False)
    return array


@pytest.mark.parametrize("function", SINGLE_VIEW)
@pytest.mark.parametrize("name", ["bullseye", "small_scale", "plain_color"])
def test_a_style_given_by_name_is_the_preset(wrist_view, ee_open, function, name):
    rgb, depth, camera = wrist_view
    by_name, by_object = rgb.copy(), rgb.copy()
    out_name = function(by_name, depth, camera, ee_open, style=name)
    out_object = function(by_object, depth, camera, ee_open, style=PRESETS[name])
    if function in (shooting_line, reticle):
        by_name, by_object = out_name, out_object
    assert np.array_equal(by_name, by_object)
    assert not np.array_equal(by_name, rgb)


def test_style_by_name_in_the_batch_and_frame_functions(wrist_view, ee_open):
    rgb, depth, camera = wrist_view
    batch = render_batch(rgb[None], depth[None], camera, batch_of(ee_open, 1), kind="wrist", style="bullseye")
    assert np.array_equal(batch[0], reticle(rgb, depth, camera, ee_open, style=PRESETS["bullseye"]))
    result = augment({"wrist": View(rgb, depth, camera, "wrist")}, ee_open, style="bullseye")
    assert np.array_equal(result.images["wrist"], batch[0])
    assert np.array_equal(reticle(rgb, depth, camera, ee_open, style=None), reticle(rgb, depth, camera, ee_open))


@pytest.mark.parametrize(
    "style, error, message", [("bulls_eye", InputError, "style: is 'bulls_eye'"), (3, TypeError, "style: is a int")]
)
def test_unknown_style_names_and_other_types_are_rejected(fixed_view, ee_open, style, error, message):
    rgb, depth, camera = fixed_view
    for call in (
        lambda: shooting_line(rgb, depth, camera, ee_open, style=style),
        lambda: render_batch(rgb[None], depth[None], camera, batch_of(ee_open, 1), kind="fixed", style=style),
        lambda: augment({"v": View(rgb, depth, camera)}, ee_open, style=style),
    ):
        with pytest.raises(error, match=message):
            call()


def test_swapped_camera_and_end_effector_raise_a_type_error_naming_them(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    calls = [lambda f=f: f(rgb.copy(), depth, ee_open, camera) for f in SINGLE_VIEW]
    calls += [
        lambda: trace(depth, ee_open, camera),
        lambda: trace_batch(depth[None], batch_of(ee_open, 1), camera),
        lambda: render_batch(rgb[None], depth[None], batch_of(ee_open, 1), camera, kind="fixed"),
    ]
    for call in calls:
        with pytest.raises(
            TypeError, match="camera: is a EndEffector; pass an aimbot.Camera \\(camera and ee are swapped"
        ):
            call()
    with pytest.raises(InputTypeError, match="ee: is a ndarray"):
        shooting_line(rgb, depth, camera, np.zeros(3))
    with pytest.raises(InputTypeError, match="View.camera: is a EndEffector"):
        View(rgb, depth, ee_open)
    with pytest.raises(InputTypeError, match="views\\['a'\\]: is a tuple"):
        augment({"a": (rgb, depth, camera)}, ee_open)


def depth_variants(depth):
    """Same depth values in other byte orders, dtypes, layouts and flags."""
    finite = np.nan_to_num(depth, posinf=0.0)
    variants = {
        "big-endian float32": big_endian(depth),
        "float64": depth.astype(np.float64),
        "big-endian float64": big_endian(depth.astype(np.float64)),
        "float16": depth.astype(np.float16).astype(np.float32),  # the reference for the float16 case below
        "read-only": read_only(depth),
        "Fortran order": np.asfortranarray(depth),
        "strided": np.repeat(depth, 2, axis=1)[:, ::2],
        "trailing axis": depth[..., None],
        "longdouble": depth.astype(np.longdouble),
    }
    return finite, variants


def test_every_depth_dtype_byte_order_and_layout_gives_the_same_trace(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    _, variants = depth_variants(depth)
    reference = trace(depth, camera, ee_open)
    assert reference.distance_m is not None
    for label, variant in variants.items():
        if label == "float16":
            continue
        result = trace(variant, camera, ee_open)
        assert (result.distance_m, result.start_visible) == (reference.distance_m, reference.start_visible), label
        assert np.array_equal(result.visible, reference.visible), label
        assert np.array_equal(
            shooting_line(rgb, variant, camera, ee_open), shooting_line(rgb, depth, camera, ee_open)
        ), label
    half = depth.astype(np.float16)
    assert np.array_equal(trace(half, camera, ee_open).visible, trace(variants["float16"], camera, ee_open).visible)


def test_big_endian_depth_in_the_batch_functions(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    ee = batch_of(ee_open, 2)
    native = trace_batch(np.stack([depth, depth]), camera, ee)
    swapped = trace_batch(big_endian(np.stack([depth, depth])), camera, ee)
    np.testing.assert_array_equal(native.distance_m, swapped.distance_m)
    images = np.stack([rgb, rgb])
    assert np.array_equal(
        render_batch(images, np.stack([depth, depth]), camera, ee, kind="fixed"),
        render_batch(images, big_endian(np.stack([depth, depth])), camera, ee, kind="fixed"),
    )


def test_integer_depth_in_any_byte_order(fixed_view, ee_open):
    _, depth, camera = fixed_view
    millimetres = np.nan_to_num(depth * 1000, posinf=0).astype(np.uint16)
    reference = trace(millimetres, camera, ee_open, depth_scale=0.001)
    for variant in (big_endian(millimetres), millimetres.astype(np.int32), read_only(millimetres)):
        assert trace(variant, camera, ee_open, depth_scale=0.001).distance_m == reference.distance_m


def test_one_compiled_kernel_serves_every_depth_variant(fixed_view, ee_open):
    from aimbot.render import _cue_frame
    from aimbot.trace import march_rays

    rgb, depth, camera = fixed_view
    shooting_line(rgb, depth, camera, ee_open)
    trace(depth, camera, ee_open)
    counts = (len(_cue_frame.signatures), len(march_rays.signatures))
    _, variants = depth_variants(depth)
    for variant in variants.values():
        shooting_line(rgb, variant, camera, ee_open)
        reticle(rgb, variant, camera, ee_open)
        trace(variant, camera, ee_open)
    shooting_line(rgb, (np.nan_to_num(depth, posinf=0) * 1000).astype(np.uint16), camera, ee_open, depth_scale=0.001)
    assert (len(_cue_frame.signatures), len(march_rays.signatures)) == counts


def test_in_place_drawing_into_a_non_contiguous_image(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    expected = shooting_line(rgb, depth, camera, ee_open)
    wide = np.zeros((rgb.shape[0], rgb.shape[1], 6), np.uint8)
    wide[..., ::2] = rgb
    view = wide[..., ::2]
    shooting_line_inplace(view, depth, camera, ee_open)
    assert np.array_equal(view, expected)


def test_non_strict_augment_returns_views_with_bad_depth_unchanged_with_the_reason(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    views = {
        "good": View(rgb, depth, camera),
        "complex": View(rgb, depth.astype(np.complex64), camera),
        "text": View(rgb, "depth.npy", camera),
        "big-endian": View(rgb, big_endian(depth), camera),
    }
    result = augment(views, ee_open, strict=False)
    assert set(result.errors) == {"complex", "text"}
    assert "depth: has dtype complex64" in result.errors["complex"]
    assert result.images["complex"] is rgb or np.array_equal(result.images["complex"], rgb)
    assert np.array_equal(result.images["big-endian"], result.images["good"])
    with pytest.raises(InputError, match="views\\['complex'\\]: depth: has dtype complex64"):
        augment(views, ee_open)


@pytest.mark.parametrize(
    "make, error, message",
    [
        (lambda: Style(reference_size_px=0), InputError, "Style.reference_size_px: is 0"),
        (lambda: Style(reference_size_px=2.5), TypeError, "Style.reference_size_px: is a float"),
        (lambda: Style(line_width_px=-1.0), InputError, "Style.line_width_px: is -1.0"),
        (lambda: Style(fixed_length_px=-3.0), InputError, "Style.fixed_length_px: is -3.0"),
        (lambda: Style(dot_radius_px=float("nan")), InputError, "Style.dot_radius_px: is nan"),
        (lambda: Style(line_open=(0, 255, 0)), TypeError, "Style.line_open: is a tuple"),
        (lambda: Style(jitter=0.1), TypeError, "Style.jitter: is a float"),
        (lambda: Style(trace={"step_m": 0.01}), TypeError, "Style.trace: is a dict"),
        (lambda: Style(rotate_with_roll="yes"), TypeError, "Style.rotate_with_roll: is a str"),
        (lambda: Jitter(seed=-1), InputError, "Jitter.seed: is -1"),
        (lambda: Jitter(position_std_m=-0.01), InputError, "Jitter.position_std_m: is -0.01"),
        (lambda: Jitter(rotation_std_deg="15"), TypeError, "Jitter.rotation_std_deg: is a str"),
        (lambda: aimbot.Color(0, 256, 0), InputError, "Color.g: is 256"),
        (lambda: TraceConfig(step_m=1e-9), InputError, "step_m: is 1e-09: 2e\\+09 points"),
        (lambda: TraceConfig(tolerance=2.5), TypeError, "tolerance: is a float"),
        (lambda: TraceConfig(max_distance_m=float("inf")), InputError, "max_distance_m: is inf"),
        (lambda: TraceConfig(holes=None), InputError, "holes: is None"),
    ],
)
def test_bad_style_and_config_values_are_rejected_naming_them(make, error, message):
    with pytest.raises(error, match=message):
        make()


def test_numpy_numbers_are_numbers():
    config = TraceConfig(tolerance=np.int64(5), step_m=np.float32(0.01))
    assert config.tolerance == 5 and type(config.tolerance) is int
    style = Style(reference_size_px=np.int64(128), line_width_px=np.float64(3.0), trace=config)
    assert style.scale_for(256, 256) == 2.0
    assert aimbot.Color(np.uint8(1), np.int64(2), 3).as_rgb() == (1, 2, 3)
    assert Jitter(seed=np.int32(4)).seed == 4
    camera = Camera(np.eye(3), np.eye(4), np.int64(8), np.int32(6))
    assert camera.shape == (6, 8)


def test_unknown_trace_override_names_itself(fixed_view, ee_open):
    _, depth, camera = fixed_view
    with pytest.raises(TypeError, match="step: is not a TraceConfig field"):
        trace(depth, camera, ee_open, step=0.01)


@pytest.mark.parametrize("scale", [1e200, 1e-200, 1e-13])
def test_quaternions_of_any_finite_scale_normalise(scale):
    q = np.array([0.1, -0.2, 0.3, 0.9])
    reference = EndEffector([0, 0, 0], q, True, "xyzw")
    scaled = EndEffector([0, 0, 0], q * scale, True, "xyzw")
    np.testing.assert_allclose(scaled.rotation, reference.rotation, atol=1e-12)
    np.testing.assert_allclose(scaled.quat, reference.quat, atol=1e-12)
    np.testing.assert_allclose(aimbot.quat_to_matrix(q * scale), reference.rotation, atol=1e-12)
    axis = TraceConfig(pointing_axis=(0.0, scale, scale)).pointing_axis
    np.testing.assert_allclose(axis, (0.0, 2**-0.5, 2**-0.5))


def test_constructors_never_touch_the_callers_arrays():
    position, quat = np.array([0.1, 0.2, 0.3]), np.array([0.0, 0.0, 0.0, 2.0])
    K, pose = np.array([[100.0, 0, 3.5], [0, 100, 3.5], [0, 0, 1]]), np.eye(4)
    ee = EndEffector(position, quat, True, "xyzw")
    camera = Camera(K, pose, 8, 8)
    for array in (position, quat, K, pose):
        assert array.flags.writeable
    assert np.array_equal(quat, [0, 0, 0, 2.0]) and ee.quat[3] == 1.0
    assert not ee.position.flags.writeable and not camera.K.flags.writeable
    assert ee.position is not position and camera.cam_from_world is not pose


def test_non_numeric_arrays_are_rejected_naming_the_argument():
    with pytest.raises(InputError, match="position: has dtype <U3"):
        EndEffector(["0.1", "0.2", "0.3"], [0, 0, 0, 1], True, "xyzw")
    with pytest.raises(InputError, match="K: has dtype complex128"):
        Camera(np.eye(3) + 0j, np.eye(4), 8, 8)
    with pytest.raises(InputError, match="cam_from_world: has shape \\(3, 3\\)"):
        Camera(np.eye(3), np.eye(3), 8, 8)


def test_ragged_depth_is_rejected_naming_the_argument(fixed_view, ee_open):
    rgb, _, camera = fixed_view
    with pytest.raises(InputError, match="depth: cannot be read as an array"):
        aimbot.metric_depth([[1, 2], [3]])
    with pytest.raises(InputError, match="depth: cannot be read as an array"):
        shooting_line(rgb, [[1.0, 2.0], [3.0]], camera, ee_open)


def blank(height=20, width=30):
    return np.zeros((height, width, 3), np.uint8)


@pytest.mark.parametrize(
    "image, message",
    [
        (read_only(blank()), "image: is read-only"),
        (np.zeros((20, 30), np.uint8), "image: has shape \\(20, 30\\)"),
        (np.zeros((20, 30, 4), np.uint8), "image: has shape \\(20, 30, 4\\)"),
        (np.zeros((20, 30, 3)), "image: has dtype float64"),
        ([[[0, 0, 0]]], "image: is a list"),
    ],
)
def test_draw_primitives_reject_images_they_cannot_draw_into(image, message):
    for call in (
        lambda: draw_line(image, (1, 1), (5, 5), 2, (255, 0, 0)),
        lambda: draw_disc(image, (3, 3), 2, (255, 0, 0)),
        lambda: draw_circle(image, (3, 3), 2, 1, (255, 0, 0)),
    ):
        with pytest.raises(InputError, match=message):
            call()


def test_draw_primitives_check_coordinates_sizes_and_colours():
    with pytest.raises(InputError, match="start_uv: contains NaN"):
        draw_line(blank(), (np.nan, 1), (5, 5), 2, (255, 0, 0))
    with pytest.raises(InputError, match="width_px: is -2"):
        draw_line(blank(), (1, 1), (5, 5), -2, (255, 0, 0))
    with pytest.raises(InputError, match="color: is \\(300, 0, 0\\)"):
        draw_disc(blank(), (3, 3), 2, (300, 0, 0))
    with pytest.raises(InputError, match="center_uv: has shape \\(3,\\)"):
        draw_circle(blank(), (3, 3, 3), 2, 1, (255, 0, 0))


@pytest.mark.parametrize("far", [1e10, 1e15, 9.3e18, 1e300])
def test_far_coordinates_draw_the_visible_part(far):
    near = blank()
    draw_line(near, (-100.0, 10.0), (1000.0, 10.0), 2, (255, 0, 0))
    distant = blank()
    draw_line(distant, (-far, 10.0), (far, 10.0), 2, (255, 0, 0))
    assert np.array_equal(distant, near)
    assert near[10, :, 0].all() and not near[:8].any() and not near[13:].any()
    outside = blank()
    draw_line(outside, (-far, -far), (far, -far), 2, (255, 0, 0))
    assert not outside.any()
    ring = blank()
    draw_circle(ring, (far, far), 3, 1, (255, 0, 0))
    assert not ring.any()


def test_draw_into_a_non_contiguous_image():
    expected = blank()
    draw_line(expected, (1, 1), (25, 15), 3, (10, 200, 30))
    wide = np.zeros((20, 30, 6), np.uint8)
    view = wide[..., ::2]
    draw_line(view, (1, 1), (25, 15), 3, (10, 200, 30))
    assert np.array_equal(view, expected) and not wide[..., 1::2].any()


def test_unpickled_float32_depth_is_read_in_place():
    """Unpickling (worker processes, Ray tasks) makes a dtype object equal to, not identical with, NumPy's
    float32: the kernels read such depth in place instead of copying it per view."""
    import pickle

    from aimbot.depth import kernel_depth

    depth = pickle.loads(pickle.dumps(np.full((8, 8), 0.5, dtype=np.float32)))
    assert depth.dtype == np.float32 and depth.dtype is not np.dtype(np.float32)
    array, scale = kernel_depth(depth, None)
    assert np.shares_memory(array, depth) and scale == 1.0 and not array.flags.writeable
    assert depth.flags.writeable  # the caller's array is not flagged
