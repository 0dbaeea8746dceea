"""The openpi wrapper: resize-with-pad, the wire format, and the whole client loop against a local server."""

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.robot.calibration import calibration_from_dict
from aimbot.robot.depth_images import DepthImageConfig
from aimbot.robot.openpi import (
    DROID_SLOTS,
    AimbotPolicy,
    CartesianEE,
    ImageSlot,
    JointStateEE,
    resize_with_pad,
)
from aimbot.robot.policy_client import WebsocketPolicyClient, connect_policy
from aimbot.robot.policy_server import FakePolicyServer

from .conftest import plane_depth

pytest.importorskip("msgpack", reason="msgpack (extra 'robot') encodes openpi's wire format")
pytest.importorskip("websockets", reason="websockets (extra 'robot') carries openpi's protocol")

STEPS = 4  # bounded client loop


def test_resize_with_pad_matches_openpi_client():
    image_tools = pytest.importorskip(
        "openpi_client.image_tools", reason="openpi-client (extra 'openpi') is the reference implementation"
    )
    rng = np.random.default_rng(0)
    for shape in [
        (480, 640, 3),
        (640, 480, 3),
        (2, 120, 160, 3),
        (3, 1, 97, 55, 3),
        (224, 224, 3),
        (50, 300, 3),
    ]:
        images = rng.integers(0, 256, size=shape, dtype=np.uint8)
        expected = image_tools.resize_with_pad(images, 224, 224)
        got = resize_with_pad(images, 224, 224)
        assert got.shape == expected.shape and got.dtype == np.uint8
        np.testing.assert_array_equal(got, expected, err_msg=str(shape))
    tall = rng.integers(0, 256, size=(100, 40, 3), dtype=np.uint8)
    np.testing.assert_array_equal(resize_with_pad(tall, 64, 96), image_tools.resize_with_pad(tall, 64, 96))


def test_resize_with_pad_geometry():
    image = np.full((480, 640, 3), 200, dtype=np.uint8)
    out = resize_with_pad(image, 224, 224)
    assert out.shape == (224, 224, 3)
    assert (out[:28] == 0).all() and (out[-28:] == 0).all()  # 640x480 -> 224x168 padded by 28 rows each side
    assert (out[28:196] == 200).all()


def test_wire_format_matches_openpi_client():
    msgpack_numpy = pytest.importorskip(
        "openpi_client.msgpack_numpy", reason="openpi-client (extra 'openpi') is the reference encoder"
    )
    from aimbot.robot.wire import packb, unpackb

    obs = {
        "image": np.arange(24, dtype=np.uint8).reshape(2, 4, 3),
        "state": np.linspace(0, 1, 8),
        "scalar": np.float32(1.5),
        "prompt": "pick up the cup",
        "nested": {"flag": np.bool_(True), "ids": np.array([1, 2], dtype=np.int64)},
    }
    assert packb(obs) == msgpack_numpy.packb(obs)
    back = unpackb(msgpack_numpy.packb(obs))
    np.testing.assert_array_equal(back["image"], obs["image"])
    assert back["scalar"] == np.float32(1.5) and back["scalar"].dtype == np.float32
    assert back["nested"]["ids"].dtype == np.int64 and back["prompt"] == "pick up the cup"
    with pytest.raises(InputError, match="dtype object"):
        packb({"bad": np.array([object()])})


#: Metres per depth count of the paper's cell: D435 shoulder cameras, a D405 on the wrist.
DEPTH_SCALES = {"left_shoulder": 0.001, "right_shoulder": 0.001, "wrist": 0.0001}


def _observation(cell, calibration, step: int) -> dict:
    """A DROID-style observation at the cell's home pose (joint 1 nudged per step)."""
    joints = cell.joints + np.array([0.01 * step, 0, 0, 0, 0, 0, 0])
    from aimbot.robot.kinematics import panda_forward_kinematics

    world_from_ee = panda_forward_kinematics(joints)
    obs = {
        "observation/joint_position": joints,
        "observation/gripper_position": np.array([0.0]),
        "prompt": "go",
    }
    for slot in DROID_SLOTS:
        camera = calibration.camera(slot.camera, world_from_ee)
        depth = plane_depth(camera)
        obs[slot.key] = np.full((camera.height, camera.width, 3), 90, dtype=np.uint8)
        counts = np.nan_to_num(depth / DEPTH_SCALES[slot.camera])  # RealSense-style counts, the camera's own unit
        obs[slot.depth_key] = counts.astype(np.uint16)
    return obs


def _cell_calibration(cell):
    return calibration_from_dict(cell.calibration_dict())


def test_wrapper_transform_augments_before_resize(cell):
    calibration = _cell_calibration(cell)

    class Recorder:
        def __init__(self):
            self.seen = []

        def infer(self, obs):
            self.seen.append(obs)
            return {"actions": np.zeros((10, 8))}

    inner = Recorder()
    policy = AimbotPolicy(inner, calibration, depth_scale=DEPTH_SCALES)
    obs = _observation(cell, calibration, 0)
    original = {key: np.array(value) for key, value in obs.items() if isinstance(value, np.ndarray)}
    result = policy.infer(obs)
    assert result["actions"].shape == (10, 8)
    sent = inner.seen[0]
    for slot in DROID_SLOTS:
        np.testing.assert_array_equal(obs[slot.key], original[slot.key])  # input untouched
        assert slot.depth_key not in sent
        assert sent[slot.key].shape == (224, 224, 3)
        plain = resize_with_pad(obs[slot.key], 224, 224)
        assert (sent[slot.key] != plain).any(axis=-1).sum() > 20, slot.camera  # a cue was drawn
        # Augmented at full resolution, then resized: equal to resizing the full-resolution cue image.
        np.testing.assert_array_equal(sent[slot.key], resize_with_pad(policy.last.images[slot.camera], 224, 224))
    assert policy.last.traces["wrist"].distance_m is not None
    assert sent["prompt"] == "go"
    np.testing.assert_array_equal(sent["observation/joint_position"], obs["observation/joint_position"])


def test_ee_sources_agree(cell):
    calibration = _cell_calibration(cell)
    from scipy.spatial.transform import Rotation

    world_from_ee = cell.world_from_ee
    euler = Rotation.from_matrix(world_from_ee[:3, :3]).as_euler("xyz")
    obs = {
        "observation/joint_position": cell.joints,
        "observation/cartesian_position": np.r_[world_from_ee[:3, 3], euler],
        "observation/gripper_position": np.array([0.75]),
    }
    from_joints = JointStateEE()(obs, calibration)
    from_pose = CartesianEE()(obs, calibration)
    np.testing.assert_allclose(from_joints.world_from_ee, from_pose.world_from_ee, atol=1e-9)
    assert from_joints.is_open is False and from_joints.gripper_width_m == pytest.approx(0.02)
    with pytest.raises(InputError, match="observation/joint_position"):
        JointStateEE()({"observation/gripper_position": [0.0]}, calibration)


def test_wrapper_errors_name_keys_and_cameras(cell):
    calibration = _cell_calibration(cell)
    with pytest.raises(InputError, match="'front' is not in the calibration"):
        AimbotPolicy(object(), calibration, slots=[ImageSlot("observation/front", "front")])
    policy = AimbotPolicy(object(), calibration, depth_scale=DEPTH_SCALES)
    obs = _observation(cell, calibration, 0)
    del obs["observation/wrist_image_left_depth"]
    with pytest.raises(InputError, match="observation/wrist_image_left_depth"):
        policy.transform(obs)


@pytest.mark.parametrize("client", ["aimbot", "openpi_client"])
def test_client_loop_over_websocket(cell, client):
    if client == "openpi_client":
        pytest.importorskip("openpi_client", reason="openpi-client (extra 'openpi') provides WebsocketClientPolicy")
    calibration = _cell_calibration(cell)

    def policy_fn(obs):
        wrist = obs["observation/wrist_image_left"]
        return {"actions": np.full((10, 8), float(wrist.mean()), dtype=np.float32), "step": len(obs)}

    with FakePolicyServer(policy_fn, metadata={"action_horizon": 10}, max_requests=STEPS) as server:
        if client == "aimbot":
            remote = WebsocketPolicyClient(server.uri)
        else:
            remote = connect_policy("127.0.0.1", server.port)
            assert type(remote).__name__ == "WebsocketClientPolicy"
        policy = AimbotPolicy(remote, calibration, depth_scale=DEPTH_SCALES)
        assert policy.get_server_metadata() == {"action_horizon": 10}
        actions = []
        for step in range(STEPS):
            obs = _observation(cell, calibration, step)
            actions.append(policy.infer(obs)["actions"])
        policy.reset()
        assert server.requests == STEPS
        received = server.observations
    assert len(received) == STEPS
    for obs, action in zip(received, actions, strict=True):
        assert set(obs) == {
            "observation/joint_position", "observation/gripper_position", "prompt",
            *(slot.key for slot in DROID_SLOTS),
        }  # fmt: skip
        for slot in DROID_SLOTS:
            assert obs[slot.key].shape == (224, 224, 3) and obs[slot.key].dtype == np.uint8
        assert action.shape == (10, 8) and action.dtype == np.float32
        np.testing.assert_allclose(action, obs["observation/wrist_image_left"].mean(), rtol=1e-6)
    # The cue moves with the arm: the wrist images differ between steps only by the drawn reticle.
    assert not np.array_equal(received[0]["observation/exterior_image_1_left"],
                              received[-1]["observation/exterior_image_1_left"])  # fmt: skip


def test_server_error_reaches_the_client(cell):
    def broken(obs):
        raise KeyError("no such key in the policy")

    with FakePolicyServer(broken, max_requests=2) as server:
        remote = WebsocketPolicyClient(server.uri)
        with pytest.raises(RuntimeError, match="no such key in the policy"):
            remote.infer({"x": np.zeros(3)})


def test_depth_images_baseline_over_websocket(cell):
    calibration = _cell_calibration(cell)
    with FakePolicyServer(max_requests=1) as server:
        remote = WebsocketPolicyClient(server.uri)
        policy = AimbotPolicy(remote, calibration, depth_scale=DEPTH_SCALES, cues=False,
                              depth_images=DepthImageConfig(near_m=0.2, far_m=1.2))  # fmt: skip
        obs = _observation(cell, calibration, 0)
        result = policy.infer(obs)
        assert result["actions"].shape == (10, 8)
        sent = server.observations[0]
    image_keys = [slot.key for slot in DROID_SLOTS]
    assert sum(key in sent for key in image_keys + [key + "_depth_image" for key in image_keys]) == 6
    for slot in DROID_SLOTS:
        np.testing.assert_array_equal(sent[slot.key], resize_with_pad(obs[slot.key], 224, 224))  # no cues
        gray = sent[slot.key + "_depth_image"]
        assert gray.shape == (224, 224, 3) and (gray[..., 0] == gray[..., 2]).all()
        assert gray.max() > 0


def test_server_is_bounded_and_stops():
    import websockets

    with FakePolicyServer(max_requests=2) as server:
        with WebsocketPolicyClient(server.uri) as remote:
            for _ in range(2):
                assert remote.infer({"x": np.zeros(2)})["actions"].shape == (10, 8)
            with pytest.raises(websockets.ConnectionClosed):
                remote.infer({"x": np.zeros(2)})  # past max_requests the server hangs up
        port = server.port
    with pytest.raises(OSError):
        WebsocketPolicyClient(f"ws://127.0.0.1:{port}", open_timeout_s=2.0)  # stopped: nothing listens


def test_each_camera_reads_integer_depth_in_its_own_unit(cell):
    """A D405 wrist counts 0.1 mm, a D435 1 mm: per camera scales (numbers or the sensor itself) give the
    metric depth's cues; one scale for all, or none, is not taken silently."""
    calibration = _cell_calibration(cell)
    obs = _observation(cell, calibration, 0)
    metric = dict(obs)
    for slot in DROID_SLOTS:
        metric[slot.depth_key] = obs[slot.depth_key] * np.float32(DEPTH_SCALES[slot.camera])
    reference = AimbotPolicy(object(), calibration, resize_to=None)
    reference.transform(metric)

    class Sensor:  # what a started RealSenseCapture answers
        def __init__(self, scale):
            self.depth_scale = scale

    for scales in (DEPTH_SCALES, {name: Sensor(scale) for name, scale in DEPTH_SCALES.items()}):
        policy = AimbotPolicy(object(), calibration, depth_scale=scales, resize_to=None)
        policy.transform(obs)
        for name in DEPTH_SCALES:
            assert policy.last.traces[name].distance_m == pytest.approx(reference.last.traces[name].distance_m,
                                                                       abs=0.005)  # fmt: skip
    one_for_all = AimbotPolicy(object(), calibration, depth_scale=0.001, resize_to=None)
    one_for_all.transform(obs)  # the wrist's 0.1 mm counts read as mm: ten times too far
    assert one_for_all.last.traces["wrist"].distance_m != pytest.approx(reference.last.traces["wrist"].distance_m,
                                                                       abs=0.05)  # fmt: skip
    with pytest.raises(InputError, match=r"depth_scale: is missing for camera 'left_shoulder', whose depth is uint16"):
        AimbotPolicy(object(), calibration).transform(obs)
    with pytest.raises(InputError, match=r"depth_scale: is missing for camera 'wrist'"):
        AimbotPolicy(object(), calibration, depth_scale={"left_shoulder": 0.001, "right_shoulder": 0.001}).transform(
            obs
        )
