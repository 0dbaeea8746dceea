"""The batched tensor engine against the numba core: same pixels for every preset, both view kinds."""

import inspect
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

import aimbot  # noqa: E402
from aimbot import PRESETS, Camera, EndEffector, InputError, synthetic  # noqa: E402
from aimbot.render import jittered  # noqa: E402
from aimbot.torch import CameraBatch, EndEffectorBatch, render, trace  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
from make_golden import GOLDEN, GOLDEN_SIZE  # noqa: E402

DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU"))]
WIDTH, HEIGHT = 160, 120
FRAMES = 24


def random_poses(count, seed=0):
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(count):
        position = tuple(rng.uniform([-0.05, -0.2, 0.12], [0.15, 0.05, 0.35]))
        poses.append(
            synthetic.gripper_pose(
                position, tilt_deg=float(rng.uniform(-40, 40)), is_open=bool(rng.integers(2)), gripper_width_m=0.04
            )
        )
    return EndEffector(
        np.stack([p.position for p in poses]),
        np.stack([p.quat for p in poses]),
        np.array([p.is_open for p in poses]),
        "xyzw",
        gripper_width_m=np.full(count, 0.04),
    )


@pytest.fixture(scope="module")
def batch():
    """FRAMES random poses; the fixed camera's views and each pose's own wrist view."""
    scene = synthetic.Scene()
    ee = random_poses(FRAMES)
    fixed = synthetic.fixed_camera(WIDTH, HEIGHT)
    fixed_rgb, fixed_depth = scene.render(fixed)
    wrists = [synthetic.wrist_camera(ee.frame(i), WIDTH, HEIGHT) for i in range(FRAMES)]
    wrist_views = [scene.render(camera) for camera in wrists]
    wrist = Camera(wrists[0].K, np.stack([c.cam_from_world for c in wrists]), WIDTH, HEIGHT)
    return {
        "ee": ee,
        "fixed": (
            np.broadcast_to(fixed_rgb, (FRAMES, HEIGHT, WIDTH, 3)).copy(),
            np.stack([fixed_depth] * FRAMES),
            fixed,
        ),
        "wrist": (np.stack([v[0] for v in wrist_views]), np.stack([v[1] for v in wrist_views]), wrist),
    }


def torch_render(rgb, depth, camera, ee, kind, style, device="cpu", **kwargs):
    images, depths = torch.from_numpy(rgb).to(device), torch.from_numpy(depth).to(device)
    return render(images, depths, camera, ee, kind=kind, style=style, **kwargs).cpu()


def pixel_difference(actual, expected):
    return np.abs(np.asarray(actual).astype(int) - np.asarray(expected).astype(int)).max(axis=-1)


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("name", [name for name in PRESETS if PRESETS[name].jitter is None])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_every_preset_draws_the_pixels_of_the_core(batch, kind, name, dtype):
    rgb, depth, camera = batch[kind]
    ee = batch["ee"]
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind=kind, style=PRESETS[name])
    actual = torch_render(rgb, depth, camera, ee, kind, PRESETS[name], dtype=dtype).numpy()
    assert (expected != rgb).any(axis=-1).any(axis=(1, 2)).sum() >= FRAMES // 3  # most frames have a cue
    difference = pixel_difference(actual, expected)
    if dtype == torch.float64:
        assert difference.max() == 0
    else:  # float32 coordinates move an anti-aliasing weight across a rounding step now and then
        assert difference.max() <= 2 and (difference > 0).mean() < 1e-4


JITTERED_PRESETS = [name for name in PRESETS if PRESETS[name].jitter is not None]


def test_the_jittered_presets_are_the_random_control_and_calibration_noise():
    assert JITTERED_PRESETS == ["random", "calibration_noise"]


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("name", JITTERED_PRESETS)
def test_a_jittered_preset_draws_the_core_pixels_for_the_same_misaligned_pose(batch, kind, name):
    rgb, depth, camera = batch[kind]
    ee = jittered(batch["ee"], PRESETS[name], camera)
    unjittered = replace(PRESETS[name], jitter=None)
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind=kind, style=unjittered)
    actual = torch_render(rgb, depth, camera, ee, kind, unjittered, dtype=torch.float64)
    assert pixel_difference(actual, expected).max() == 0


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("name", JITTERED_PRESETS)
def test_a_jittered_preset_is_seeded_per_sample(batch, kind, name):
    rgb, depth, camera = batch[kind]
    ee = batch["ee"]
    jitter = torch_render(rgb, depth, camera, ee, kind, name)
    again = torch_render(rgb, depth, camera, ee, kind, name)
    plain = torch_render(rgb, depth, camera, ee, kind, "default")
    assert torch.equal(jitter, again)
    assert (pixel_difference(jitter, plain) > 0).any(axis=(1, 2)).mean() > 0.5
    # A sample's cue does not depend on the batch it comes in.
    one = EndEffector(ee.position[3:4], ee.quat[3:4], ee.is_open[3:4], ee.quat_order)
    one_camera = Camera(camera.K, camera.cam_from_world[3:4], WIDTH, HEIGHT) if kind == "wrist" else camera
    alone = torch_render(rgb[3:4], depth[3:4], one_camera, one, kind, name)
    assert torch.equal(alone[0], jitter[3])


def test_float_channels_first_images_get_the_same_cues(batch):
    rgb, depth, camera = batch["fixed"]
    ee = batch["ee"]
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind="fixed")
    chw = torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255
    out = render(chw, torch.from_numpy(depth), camera, ee, kind="fixed")
    assert out.shape == chw.shape and out.dtype == torch.float32
    hwc = (out.permute(0, 2, 3, 1) * 255).round().to(torch.uint8).numpy()
    difference = pixel_difference(hwc, expected)
    assert difference.max() <= 1 and (difference > 0).mean() < 1e-3


def test_channels_first_uint8_images_get_the_same_cues(batch):
    rgb, depth, camera = batch["wrist"]
    ee = batch["ee"]
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind="wrist")
    chw = torch.from_numpy(rgb).permute(0, 3, 1, 2).contiguous()
    out = render(chw, torch.from_numpy(depth), camera, ee, kind="wrist", dtype=torch.float64)
    assert torch.equal(out.permute(0, 2, 3, 1), torch.from_numpy(expected))


def test_inputs_are_left_untouched_and_hidden_views_unchanged(batch):
    rgb, depth, camera = batch["fixed"]
    ee = batch["ee"]
    images = torch.from_numpy(rgb.copy())
    out = render(images, torch.from_numpy(depth), camera, ee)
    assert torch.equal(images, torch.from_numpy(rgb))
    hidden = ~aimbot.trace_batch(depth, camera, ee).start_visible
    assert hidden.any()
    assert torch.equal(out[torch.from_numpy(hidden)], images[torch.from_numpy(hidden)])


def test_open_draws_the_longest_span_closed_draws_every_span():
    """A thin occluder cuts the ray in two spans; the same scene as tests/test_render.py."""
    k = aimbot.intrinsics_from_fov(60.0, WIDTH, HEIGHT)
    camera = Camera.look_at(k, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), WIDTH, HEIGHT, up=(0.0, 1.0, 0.0))
    ee = EndEffector.from_euler([[-0.15, 0.0, 0.3]] * 2, [[0.0, 95.0, 0.0]] * 2, np.array([True, False]), degrees=True)
    depth = np.full((HEIGHT, WIDTH), 1.0, np.float32)
    start_u = int(aimbot.trace(depth, camera, ee.frame(0)).start_uv[0])
    depth[:, start_u + 12 : start_u + 15] = 0.5
    rgb = np.full((2, HEIGHT, WIDTH, 3), 255, np.uint8)
    depths = np.stack([depth, depth])
    expected = aimbot.render_batch(rgb, depths, camera, ee, kind="fixed")
    assert not np.array_equal(expected[0], expected[1])
    actual = torch_render(rgb, depths, camera, ee, "fixed", None, dtype=torch.float64)
    assert pixel_difference(actual, expected).max() == 0


def test_the_reticle_turns_with_the_roll_as_the_core_draws_it(batch):
    rgb, depth, camera = batch["wrist"]
    ee = batch["ee"]
    rolled = EndEffector.from_rotation_matrix(
        ee.position, ee.rotation @ aimbot.euler_to_matrix([0.0, 0.0, 30.0], degrees=True), ee.is_open
    )
    style = replace(aimbot.DEFAULT_STYLE, rotate_with_roll=True)
    expected = aimbot.render_batch(rgb, depth, camera, rolled, kind="wrist", style=style)
    assert not np.array_equal(expected, aimbot.render_batch(rgb, depth, camera, rolled, kind="wrist"))
    actual = torch_render(rgb, depth, camera, rolled, "wrist", style, dtype=torch.float64)
    assert pixel_difference(actual, expected).max() == 0


@pytest.mark.parametrize("name", PRESETS)
def test_every_preset_matches_the_core_golden_image(name):
    """The panels of scripts/make_golden.py, drawn by the tensor engine (random, calibration_noise: the core's
    misaligned pose, per camera for the latter)."""
    width, height = GOLDEN_SIZE
    scene = synthetic.Scene()
    style = PRESETS[name]
    fixed = synthetic.fixed_camera(width, height)
    fixed_rgb, fixed_depth = scene.render(fixed)
    rows = []
    for is_open, width_m in ((True, 0.08), (False, 0.04)):
        true_ee = synthetic.gripper_pose(is_open=is_open, gripper_width_m=width_m)
        wrist = synthetic.wrist_camera(true_ee, width, height)
        wrist_rgb, wrist_depth = scene.render(wrist)
        drawn_style = replace(style, jitter=None)
        views = []
        for kind, rgb, depth, camera in (
            ("fixed", fixed_rgb, fixed_depth, fixed),
            ("wrist", wrist_rgb, wrist_depth, wrist),
        ):
            ee = jittered(true_ee, style, camera)  # per camera for calibration_noise
            one = EndEffector(
                ee.position[None], ee.quat[None], [is_open], ee.quat_order, gripper_width_m=np.array([width_m])
            )
            views.append(torch_render(rgb[None], depth[None], camera, one, kind, drawn_style)[0])
        rows.append(np.concatenate(views, axis=1))
    actual = np.concatenate(rows, axis=0)
    from PIL import Image

    expected = np.asarray(Image.open(GOLDEN / f"{name}.png").convert("RGB"))
    difference = pixel_difference(actual, expected)
    assert difference.max() <= 2 and (difference > 0).mean() < 0.001, f"{name}: {(difference > 0).sum()} pixels differ"


@pytest.mark.parametrize("device", DEVICES)
def test_the_device_of_the_images_is_the_device_of_the_work(batch, device):
    rgb, depth, camera = batch["fixed"]
    ee = batch["ee"]
    expected = torch_render(rgb, depth, camera, ee, "fixed", "default")
    images = torch.from_numpy(rgb).to(device)
    out = render(images, torch.from_numpy(depth).to(device), camera, ee, kind="fixed")
    assert out.device == images.device
    assert (pixel_difference(out.cpu(), expected) > 0).mean() < 1e-4


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_an_empty_batch_comes_back_empty(batch, kind):
    rgb, depth, camera = batch["fixed"]
    ee = batch["ee"]
    out = render(
        torch.from_numpy(rgb[:0]),
        torch.from_numpy(depth[:0]),
        camera,
        EndEffectorBatch(ee.world_from_ee[:0], ee.is_open[:0]),
        kind=kind,
    )
    assert out.shape == (0, HEIGHT, WIDTH, 3)


def test_bad_inputs_name_the_argument(batch):
    rgb, depth, camera = batch["fixed"]
    ee = batch["ee"]
    images, depths = torch.from_numpy(rgb), torch.from_numpy(depth)
    args = (camera, EndEffectorBatch(ee.world_from_ee, ee.is_open))
    with pytest.raises(InputError, match="depth"):
        render(images, depths[:3], *args)
    with pytest.raises(InputError, match="images"):
        render(images[0], depths, *args)
    with pytest.raises(InputError, match="world_from_ee"):
        render(images, depths, camera, EndEffectorBatch(ee.world_from_ee[:3], ee.is_open))
    with pytest.raises(InputError, match="depth_scale"):
        render(images, (depths * 1000).to(torch.int32), *args)
    with pytest.raises(InputError, match="gripper_width_m"):
        render(images, depths, *args, kind="wrist", style="grasp_sense")


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_drawing_in_place_draws_the_same_pixels_into_the_images_themselves(batch, kind):
    rgb, depth, camera = batch[kind]
    ee = batch["ee"]
    expected = torch_render(rgb, depth, camera, ee, kind, "default")
    images = torch.from_numpy(rgb.copy())
    geometry = (camera, ee)
    out = render(images, torch.from_numpy(depth), *geometry, kind=kind, inplace=True)
    assert out is images and torch.equal(images, expected)
    # A channels-first view of channels-last memory (a decoded frame permuted, as LeRobot returns it).
    channels_first = torch.from_numpy(rgb.copy()).permute(0, 3, 1, 2)
    out = render(channels_first, torch.from_numpy(depth), *geometry, kind=kind, inplace=True)
    assert out is channels_first and torch.equal(channels_first.permute(0, 2, 3, 1), expected)
    with pytest.raises(InputError, match="gaps in memory"):
        render(images[:, :, ::2], torch.from_numpy(depth)[:, :, ::2], *geometry, kind=kind, inplace=True)


@pytest.mark.parametrize("name", ["default", "official_libero"])
@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_contact_and_holding_draw_the_pixels_of_the_core(kind, name):
    """The core's rules at contact and while holding: the origin's own slack test (``z - slack < depth``)
    and, with no visible ray point, a reticle at the origin with the longest arms (distance 0)."""
    camera = Camera.look_at(
        np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]]), (0, 0, 1), (0, 0, 0), 320, 240, up=(0, 1, 0)
    )
    rows = []
    for height, in_front in [(0.009, None), (0.012, None), (0.3, 0.02), (0.3, 0.029), (0.3, 0.045), (0.3, 0.055)]:
        depth = np.full((240, 320), 1.0, np.float32)
        ee = EndEffector.from_euler([0.02, 0.01, height], [0.0, 180.0 if in_front is None else 95.0, 0.0], False)
        if in_front is not None:  # a held object's face this far in front of the end-effector origin
            uv, z = camera.project(ee.position[None])
            u, v = np.round(uv[0]).astype(int)
            depth[v - 12 : v + 13, u - 12 : u + 13] = z[0] - in_front
        rows.append((depth, ee))
    depth = np.stack([d for d, _ in rows])
    ee = EndEffector(
        np.stack([e.position for _, e in rows]), np.stack([e.quat for _, e in rows]), np.zeros(len(rows), bool), "xyzw"
    )
    rgb = np.zeros((len(rows), 240, 320, 3), np.uint8)
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind=kind, style=name)
    actual = torch_render(rgb, depth, camera, ee, kind, name, dtype=torch.float64).numpy()
    assert (expected != rgb).any(axis=-1).any(axis=(1, 2)).sum() >= 4
    assert pixel_difference(actual, expected).max() == 0


@pytest.mark.parametrize(
    "change",
    [
        {"roll_angle": "camera_frame", "rotate_with_roll": True},
        {"reticle_distance": "camera_z"},
        {"reticle_gap_divisor": 6},
        {"reticle_gap_divisor": 8},  # about half the arms of the batch are under 8 px: no gap there
        {"reticle_center_sizes": aimbot.CenterDotSizes(short_below_px=20.0, long_above_px=30.0)},
        {"reticle_center_sizes": aimbot.CenterDotSizes(), "reticle_shape": "bullseye"},
        {"trace": aimbot.TraceConfig(occlusion_patch_px=2, depth_epsilon_m=0.0)},
    ],
    ids=["roll", "camera_z", "gap", "partial_gap", "center_sizes", "bullseye_center_sizes", "patch"],
)
def test_each_option_of_the_official_rendering_draws_the_core_pixels(batch, change):
    """Each official LIBERO option alone on the default style, on the wrist views (float64: identical)."""
    rgb, depth, camera = batch["wrist"]
    ee = batch["ee"]
    style = replace(PRESETS["default"], **change)
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind="wrist", style=style)
    assert not np.array_equal(expected, aimbot.render_batch(rgb, depth, camera, ee, kind="wrist"))  # the option counts
    actual = torch_render(rgb, depth, camera, ee, "wrist", style, dtype=torch.float64).numpy()
    assert pixel_difference(actual, expected).max() == 0


def test_the_six_tensor_form_warns_and_draws_the_same_pixels(batch):
    rgb, depth, camera = batch["wrist"]
    ee = batch["ee"]
    images, depths = torch.from_numpy(rgb), torch.from_numpy(depth)
    new = render(images, depths, camera, ee, kind="wrist", style="grasp_sense")
    tensors = CameraBatch(torch.from_numpy(camera.K), torch.from_numpy(camera.cam_from_world))
    assert torch.equal(new, render(images, depths, tensors, EndEffectorBatch.of(ee), kind="wrist", style="grasp_sense"))
    with pytest.warns(DeprecationWarning, match=r"aimbot.torch.render\(\) with raw K, cam_from_world, world_from_ee"):
        old = render(images, depths, camera.K, camera.cam_from_world, ee.world_from_ee, ee.is_open, "wrist",
                     "grasp_sense", gripper_width_m=ee.gripper_width_m)  # fmt: skip
    assert torch.equal(old, new) and not torch.equal(new, images)
    with pytest.warns(DeprecationWarning, match=r"aimbot.torch.trace\(\) with raw K"):
        old_ray = trace(depths, camera.K, camera.cam_from_world, ee.world_from_ee, "wrist")
    new_ray = trace(depths, camera, ee, kind="wrist")
    assert torch.equal(old_ray.stop_uv.nan_to_num(-1), new_ray.stop_uv.nan_to_num(-1))
    with pytest.raises(InputError, match="camera: is a ndarray; pass an aimbot.torch.CameraBatch"):
        render(images, depths, camera.K, ee)
    for function in (render, trace):
        parameters = inspect.signature(function).parameters.values()
        data = [p.name for p in parameters if p.kind is p.POSITIONAL_OR_KEYWORD]
        assert data[-2:] == ["camera", "ee"]
        assert all(p.kind is p.KEYWORD_ONLY for p in parameters if p.name not in data)


@pytest.mark.parametrize("name", ["official_libero", "official_libero_regen"])
@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_official_rules_are_drawn_by_the_core_in_every_layout(batch, kind, name):
    """A style with TraceConfig.rules="official_libero" is drawn by the core view by view: the same pixels in
    uint8 and float32, channels last and first; the tensor march refuses those rules."""
    rgb, depth, camera = batch[kind]
    ee = batch["ee"]
    expected = aimbot.render_batch(rgb, depth, camera, ee, kind=kind, style=name)
    assert np.array_equal(torch_render(rgb, depth, camera, ee, kind, name).numpy(), expected)
    first = torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 255
    drawn = render(first, torch.from_numpy(depth), camera, ee, kind=kind, style=name)
    assert pixel_difference((drawn.permute(0, 2, 3, 1) * 255).round().byte().numpy(), expected).max() <= 1
    layers = aimbot.torch.cue_layer(torch.from_numpy(depth), camera, ee, kind=kind, style=name, channels_last=True)
    over = aimbot.torch.composite(torch.from_numpy(rgb), layers, channels_last=True)
    assert pixel_difference(over.numpy(), expected).max() <= 1
    with pytest.raises(InputError, match="config.rules"):
        trace(torch.from_numpy(depth), camera, ee, kind=kind, config=PRESETS[name].trace)
