"""DrawCues on samples and collated batches: the engine's pixels, picklable, in DataLoader worker processes."""

import pickle
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

import aimbot  # noqa: E402
from aimbot import InputError  # noqa: E402
from aimbot.torch import (  # noqa: E402
    CameraBatch,
    CameraFeatures,
    DrawCues,
    EndEffectorBatch,
    EndEffectorFeatures,
    quat_to_matrix,
    render,
)
from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames  # noqa: E402
from aimbot.torch.transform import select  # noqa: E402

DATASET = SyntheticFrames(length=8, width=96, height=72)


def collate(samples):
    return torch.utils.data.default_collate(samples)


def direct_render(sample, key, style="default"):
    """What the engine draws for one camera of a collated batch, from the features by hand."""
    state = sample["observation.state"]
    pose = torch.eye(4).repeat(len(state), 1, 1)
    pose[:, :3, :3] = quat_to_matrix(state[:, 3:7])
    pose[:, :3, 3] = state[:, :3]
    if key == FRONT:
        cam_from_world = sample["observation.front.cam_from_world"]
    else:
        cam_from_world = torch.linalg.inv(pose @ sample["observation.wrist.ee_from_cam"])
    kind = "fixed" if key == FRONT else "wrist"
    k = sample[key.replace("images.", "") + ".K"]
    return render(
        sample[key],
        sample[key + "_depth"],
        CameraBatch(k, cam_from_world),
        EndEffectorBatch(pose, state[:, 7] > 0.06, state[:, 7]),
        kind=kind,
        style=style,
    )


@pytest.mark.parametrize("style", ["default", "grasp_sense", "bullseye", "random", "calibration_noise"])
def test_a_batch_gets_the_engine_cues_and_loses_its_depth(style):
    batch = collate([DATASET[i] for i in range(len(DATASET))])
    out = DATASET.draw_cues(style)(batch)
    assert FRONT + "_depth" not in out and WRIST + "_depth" not in out and FRONT + "_depth" in batch
    for key in (FRONT, WRIST):
        assert out[key].shape == batch[key].shape and out[key].dtype == batch[key].dtype
        changed = (out[key] != batch[key]).flatten(1).any(1)
        assert changed.sum() >= len(DATASET) // 3
        if aimbot.PRESETS[style].jitter is None:
            assert (out[key] - direct_render(batch, key, style)).abs().max() < 2 / 255


@pytest.mark.parametrize("style", ["default", "random", "calibration_noise"])
def test_a_sample_gets_the_cues_of_its_row_in_a_batch(style):
    # One sample is drawn by the numba core, a batch by the tensor engine: the same cues (for "random" and
    # "calibration_noise", the same misaligned pose, per camera for the latter), within the anti-aliasing
    # rounding of the engine's float32 coordinates.
    draw = DATASET.draw_cues(style, drop_depth=False)
    batch = draw(collate([DATASET[i] for i in range(len(DATASET))]))
    for i in range(len(DATASET)):
        sample = DATASET[i]
        alone = draw(sample)
        assert alone[FRONT].shape == sample[FRONT].shape and alone[FRONT].dtype == torch.float32
        assert FRONT + "_depth" in alone
        for key in (FRONT, WRIST):
            difference = (alone[key] - batch[key][i]).abs().amax(0)
            assert difference.max() < 2.5 / 255 and (difference > 0.5 / 255).float().mean() < 1e-3, (i, key)
            assert not torch.equal(alone[key], sample[key]) or torch.equal(batch[key][i], sample[key])


@pytest.mark.parametrize("layout", ["float (3, H, W)", "uint8 (3, H, W)", "uint8 (H, W, 3)"])
@pytest.mark.parametrize("inplace", [False, True])
def test_one_sample_on_the_cpu_gets_the_core_pixels(layout, inplace):
    draw = replace(DATASET.draw_cues("grasp_sense"), inplace=inplace)
    for i in range(4):
        sample = DATASET[i]
        uint8 = {key: (sample[key] * 255).round().to(torch.uint8) for key in (FRONT, WRIST)}
        if layout != "float (3, H, W)":
            for key in (FRONT, WRIST):
                sample[key] = uint8[key].permute(1, 2, 0).contiguous() if layout.endswith("3)") else uint8[key]
        given = {key: sample[key] for key in (FRONT, WRIST)}
        before = {key: value.clone() for key, value in given.items()}
        out = draw(sample)
        for key, kind in ((FRONT, "fixed"), (WRIST, "wrist")):
            assert (out[key] is given[key]) == inplace
            assert torch.equal(given[key], out[key] if inplace else before[key])
            state = sample["observation.state"].double().numpy()
            ee = aimbot.EndEffector(state[:3], state[3:7], state[7] > 0.06, "xyzw", gripper_width_m=float(state[7]))
            K = sample[key.replace("images.", "") + ".K"].double().numpy()
            if key == FRONT:
                camera = aimbot.Camera(K, sample["observation.front.cam_from_world"].double().numpy(), 96, 72)
            else:
                world_from_cam = ee.world_from_ee @ sample["observation.wrist.ee_from_cam"].double().numpy()
                camera = aimbot.Camera.from_world_from_cam(K, world_from_cam, 96, 72)
            rgb = before[key] if layout.endswith("3)") else before[key].permute(1, 2, 0)
            rgb = rgb.numpy() if rgb.dtype == torch.uint8 else (rgb * 255).round().to(torch.uint8).numpy()
            depth = sample[key + "_depth"][0].numpy()
            cue = aimbot.shooting_line if kind == "fixed" else aimbot.reticle
            expected = cue(rgb, depth, camera, ee, style="grasp_sense")
            drawn = out[key]
            hwc = drawn if layout.endswith("3)") else drawn.permute(1, 2, 0)
            if layout == "float (3, H, W)":  # the core's weights blended in float: its levels before rounding
                assert (hwc * 255 - torch.from_numpy(expected)).abs().max() <= 1.0
            else:
                assert torch.equal(hwc, torch.from_numpy(expected))


def test_time_steps_stacked_per_sample_are_drawn_each():
    batch = collate([DATASET[i] for i in range(6)])
    stacked = {key: value.reshape(3, 2, *value.shape[1:]) for key, value in batch.items()}
    draw = DATASET.draw_cues()
    out = draw(stacked)
    flat = draw(batch)
    assert torch.equal(out[WRIST].reshape(flat[WRIST].shape), flat[WRIST])


def test_the_transform_pickles_and_runs_in_spawned_dataloader_workers():
    draw = DATASET.draw_cues("random")
    assert pickle.loads(pickle.dumps(draw)) == draw
    loader = torch.utils.data.DataLoader(
        Drawn(DATASET, draw), batch_size=4, num_workers=2, multiprocessing_context="spawn"
    )
    drawn = torch.cat([batch[WRIST] for batch in loader])
    expected = collate([draw(DATASET[i]) for i in range(len(DATASET))])[WRIST]
    assert torch.equal(drawn, expected)


class Drawn(torch.utils.data.Dataset):
    """A dataset whose samples pass through a transform (how a transform rides along into workers)."""

    def __init__(self, dataset, transform):
        self.dataset, self.transform = dataset, transform

    def __len__(self):
        return len(self.dataset)

    def __getitem__(self, index):
        return self.transform(self.dataset[index])


@pytest.mark.parametrize(
    "device",
    ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU"))],
)
def test_a_collated_batch_is_drawn_on_its_device(device):
    batch = collate([DATASET[i] for i in range(len(DATASET))])
    on_device = {key: value.to(device) for key, value in batch.items()}
    out = DATASET.draw_cues()(on_device)
    assert out[FRONT].device.type == device
    assert (out[FRONT].cpu() - DATASET.draw_cues()(batch)[FRONT]).abs().max() < 2 / 255


def test_constant_cameras_and_other_pose_formats_read_the_same_geometry():
    batch = collate([DATASET[i] for i in range(len(DATASET))])
    draw = DATASET.draw_cues()
    front_k = batch["observation.front.K"][0].numpy()
    constant = replace(draw, cameras=(replace(draw.cameras[0], K=front_k), draw.cameras[1]))
    assert isinstance(constant.cameras[0].K, tuple)
    state = batch["observation.state"]
    pose = torch.eye(4).repeat(len(state), 1, 1)
    pose[:, :3, :3] = quat_to_matrix(state[:, 3:7])
    pose[:, :3, 3] = state[:, :3]
    wxyz = dict(batch, **{"pose": pose.flatten(1), "observation.state": state[:, [0, 1, 2, 6, 3, 4, 5, 7]]})
    by_matrix = replace(draw, ee=replace(draw.ee, world_from_ee="pose"))
    by_wxyz = replace(draw, ee=replace(draw.ee, rotation_format="quat_wxyz"))
    expected = draw(batch)
    for variant, sample in ((constant, batch), (by_matrix, wxyz), (by_wxyz, wxyz)):
        out = variant(sample)
        for key in (FRONT, WRIST):
            assert (out[key] - expected[key]).abs().max() < 2 / 255


def test_feature_references_select_columns():
    sample = {"state": torch.arange(10.0).reshape(2, 5)}
    assert select(sample, "state", (2,)).shape == (2, 5)
    assert select(sample, "state[1:3]", (2,)).tolist() == [[1.0, 2.0], [6.0, 7.0]]
    assert select(sample, "state[-1]", (2,)).tolist() == [[4.0], [9.0]]
    with pytest.raises(InputError, match="names no feature"):
        select(sample, "action[0]", (2,))


def test_misconfigured_features_are_rejected():
    with pytest.raises(InputError, match="cam_from_world and ee_from_cam"):
        CameraFeatures("image", "depth", K=np.eye(3))
    with pytest.raises(InputError, match="K"):
        CameraFeatures("image", "depth", K=np.eye(4), cam_from_world=np.eye(4))
    with pytest.raises(InputError, match="rotation_format"):
        EndEffectorFeatures(rotation_format="euler")
    with pytest.raises(InputError, match=r"EndEffectorFeatures.rotation_format: is missing \(no quaternion order"):
        EndEffectorFeatures(position="observation.state[0:3]", rotation="observation.state[3:7]")
    EndEffectorFeatures(world_from_ee="observation.pose")  # a whole pose needs no rotation format
    with pytest.raises(InputError, match="cameras"):
        DrawCues(cameras=(), ee=EndEffectorFeatures(rotation_format="quat_xyzw"))


def test_drawing_in_place_reuses_the_batch_tensors():
    batch = collate([DATASET[i] for i in range(len(DATASET))])
    expected = DATASET.draw_cues()(batch)
    front = batch[FRONT]
    out = replace(DATASET.draw_cues(), inplace=True)(batch)
    assert out[FRONT].data_ptr() == front.data_ptr() and torch.equal(front, expected[FRONT])


def test_drawing_in_place_reuses_a_permuted_sample_image():
    sample = DATASET[0]
    front = sample[FRONT]
    assert not front.is_contiguous()  # (3, H, W) view of (H, W, 3) memory, as a decoded frame permuted
    expected = DATASET.draw_cues()(DATASET[0])
    out = replace(DATASET.draw_cues(), inplace=True)(sample)
    assert out[FRONT].data_ptr() == front.data_ptr() and torch.equal(front, expected[FRONT])


def _error(draw, sample) -> str:
    with pytest.raises(InputError) as raised:
        draw(sample)
    return str(raised.value)


def test_a_non_finite_pose_raises_alone_and_in_a_batch_naming_the_feature_and_row():
    draw = DATASET.draw_cues()
    sample = DATASET[0]
    sample["observation.state"][0] = float("nan")
    assert _error(draw, sample).startswith("observation.state[0:3]: holds NaN or infinity; ")
    batch = collate([DATASET[i] for i in range(4)])
    batch["observation.state"][2, 1] = float("inf")
    assert _error(draw, batch).startswith("observation.state[0:3]: row 2 of 4 holds NaN or infinity; ")
    batch = collate([DATASET[i] for i in range(4)])
    batch["observation.state"][1, 3:7] = 0.0  # finite, but no rotation
    assert _error(draw, batch).startswith("observation.state[3:7]: row 1 of 4 is no rotation")
    batch = collate([DATASET[i] for i in range(4)])
    batch["observation.front.K"][3, 0, 0] = float("nan")
    assert _error(draw, batch).startswith("observation.front.K: row 3 of 4 holds NaN")
    stacked = {key: torch.stack([value, value], dim=1) for key, value in batch.items()}  # (B, T) time steps
    assert _error(draw, stacked).startswith("observation.front.K: row (3, 0) of (4, 2) holds NaN")


def test_the_engine_rejects_a_non_finite_pose_row():
    batch = collate([DATASET[i] for i in range(4)])
    pose = torch.eye(4).repeat(4, 1, 1)
    pose[1, 0, 3] = float("nan")
    camera = CameraBatch(batch["observation.front.K"], batch["observation.front.cam_from_world"])
    with pytest.raises(InputError, match=r"^world_from_ee: row 1 of 4 holds NaN or infinity"):
        render(batch[FRONT], batch[FRONT + "_depth"], camera, EndEffectorBatch(pose, True))


@pytest.mark.parametrize("batched", [False, True])
def test_a_wrong_depth_names_its_feature_and_camera(batched):
    draw = DATASET.draw_cues()
    sample = collate([DATASET[i] for i in range(4)]) if batched else DATASET[0]
    sample[WRIST + "_depth"] = sample[WRIST + "_depth"][..., :10, :]
    message = _error(draw, sample)
    assert message.startswith(f"{WRIST}_depth (the depth of camera {WRIST!r}): is "), message
    sample = collate([DATASET[i] for i in range(4)]) if batched else DATASET[0]
    sample[FRONT] = sample[FRONT][..., :2, :, :]
    assert _error(draw, sample).startswith(f"{FRONT}: ")
