"""The RealSense adapter, driven by a mocked pipeline that feeds synthetic frames through its code path."""

from types import SimpleNamespace

import numpy as np
import pytest

from aimbot.camera import Camera
from aimbot.errors import InputError
from aimbot.geometry import euler_to_matrix, rigid_transform
from aimbot.robot.realsense import (
    RealSenseCapture,
    RealSenseConfig,
    color_from_depth_matrix,
    frame_from_frameset,
)
from aimbot.robot.sensor import Intrinsics, SensorDepthConfig

from .test_sensor import COLOR, DEPTH, _plane_depth

COLOR_FROM_DEPTH = rigid_transform(euler_to_matrix([0.01, 0.02, -0.01]), [0.015, 0.0, 0.001])


def _rs_intrinsics(intr: Intrinsics):
    """A real ``pyrealsense2.intrinsics`` when installed, else a stand-in with the same fields."""
    try:
        import pyrealsense2 as rs
    except ImportError:
        return SimpleNamespace(**{k: getattr(intr, k) for k in ("fx", "fy", "ppx", "ppy", "width", "height")},
                               model="distortion.brown_conrady", coeffs=[0.0] * 5)  # fmt: skip
    out = rs.intrinsics()
    out.width, out.height = intr.width, intr.height
    out.fx, out.fy, out.ppx, out.ppy = intr.fx, intr.fy, intr.ppx, intr.ppy
    out.model = rs.distortion.brown_conrady
    out.coeffs = [0.0] * 5
    return out


class FakeProfile:
    def __init__(self, intr: Intrinsics, name: str):
        self.intr, self.name = intr, name

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        return _rs_intrinsics(self.intr)

    def get_extrinsics_to(self, other):
        assert (self.name, other.name) == ("depth", "color")
        # librealsense: rotation column-major, translation in metres.
        return SimpleNamespace(rotation=COLOR_FROM_DEPTH[:3, :3].flatten(order="F").tolist(),
                               translation=COLOR_FROM_DEPTH[:3, 3].tolist())  # fmt: skip


class FakeFrame:
    def __init__(self, data: np.ndarray, profile: FakeProfile, number: int):
        self.data, self.profile, self.number = data, profile, number

    def __bool__(self):
        return True

    def get_data(self):
        return self.data

    def get_profile(self):
        return self.profile

    def get_timestamp(self):
        return 1000.0 + self.number * 1000.0 / 15

    def get_frame_number(self):
        return self.number


class FakeFrameset:
    def __init__(self, color: FakeFrame, depth: FakeFrame):
        self.color, self.depth = color, depth

    def get_color_frame(self):
        return self.color

    def get_depth_frame(self):
        return self.depth


def _raw_frames(count: int, depth_unit: float) -> list[FakeFrameset]:
    """Unaligned framesets: colour 320x240, depth 200x160 from a camera 1.5 cm to the side."""
    depth_true = _plane_depth(DEPTH, np.linalg.inv(COLOR_FROM_DEPTH))
    frames = []
    for i in range(count):
        rgb = np.full((COLOR.height, COLOR.width, 3), 10 * i, dtype=np.uint8)
        raw = np.round(depth_true / depth_unit).astype(np.uint16)
        raw[:, :3] = 0  # the left edge has no reading, as on a real D4xx
        frames.append(FakeFrameset(FakeFrame(rgb, FakeProfile(COLOR, "color"), i),
                                   FakeFrame(raw, FakeProfile(DEPTH, "depth"), i)))  # fmt: skip
    return frames


class FakePipeline:
    def __init__(self, frames, depth_scale):
        self.frames, self.depth_scale = list(frames), depth_scale
        self.started_with = None
        self.stopped = False

    def start(self, config):
        self.started_with = config
        sensor = SimpleNamespace(get_depth_scale=lambda: self.depth_scale)
        return SimpleNamespace(get_device=lambda: SimpleNamespace(first_depth_sensor=lambda: sensor))

    def wait_for_frames(self, timeout_ms):
        assert timeout_ms > 0
        return self.frames.pop(0)

    def stop(self):
        self.stopped = True


class FakeAligner:
    """Stands in for ``rs.align(rs.stream.color)``: returns depth registered to colour at half resolution."""

    def __init__(self):
        self.calls = 0

    def process(self, frames):
        self.calls += 1
        half = Intrinsics.from_K(Camera(COLOR.K, np.eye(4), COLOR.width, COLOR.height).resized(160, 120).K, 160, 120)
        depth = np.round(_plane_depth(half, np.eye(4)) / 0.001).astype(np.uint16)
        return FakeFrameset(frames.color, FakeFrame(depth, FakeProfile(half, "depth"), frames.depth.number))


def test_frameset_reprojected_without_the_sdk():
    frames = _raw_frames(1, 0.001)
    out = frame_from_frameset(frames[0], SensorDepthConfig(depth_scale=0.001), "reproject")
    assert out.rgb.shape == (240, 320, 3) and out.depth_m.shape == (240, 320) and out.depth_m.dtype == np.float32
    np.testing.assert_allclose(out.K, COLOR.K)
    expected = _plane_depth(COLOR, np.eye(4))
    valid = np.isfinite(out.depth_m)
    assert valid[20:-20, 30:-30].mean() > 0.97
    assert np.median(np.abs(out.depth_m[valid] - expected[valid])) < 1e-3
    assert out.frame_number == 0 and out.timestamp_ms == pytest.approx(1000.0)


def test_color_from_depth_reads_column_major_rotation():
    extrinsics = FakeProfile(DEPTH, "depth").get_extrinsics_to(FakeProfile(COLOR, "color"))
    np.testing.assert_allclose(color_from_depth_matrix(extrinsics), COLOR_FROM_DEPTH, atol=1e-12)


def test_capture_with_mocked_pipeline_sdk_alignment():
    rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (extra 'realsense') builds the stream config")
    pipeline = FakePipeline(_raw_frames(3, 0.001), depth_scale=0.001)
    aligner = FakeAligner()
    with RealSenseCapture(RealSenseConfig(width=320, height=240, fps=15), pipeline=pipeline, aligner=aligner) as cam:
        assert isinstance(pipeline.started_with, rs.config)
        frames = [cam.read() for _ in range(3)]
    assert pipeline.stopped and aligner.calls == 3
    expected = _plane_depth(COLOR, np.eye(4))
    for i, frame in enumerate(frames):
        assert (frame.rgb == 10 * i).all() and frame.frame_number == i
        # Half-resolution aligned depth resized nearest to colour: every colour pixel gets a reading
        # within the error of taking the depth of a neighbour pixel on a tilted plane.
        assert np.isfinite(frame.depth_m).all()
        assert np.abs(frame.depth_m - expected).max() < 0.01


def test_capture_reads_device_depth_scale_and_reprojects():
    pytest.importorskip("pyrealsense2", reason="pyrealsense2 (extra 'realsense') builds the stream config")
    unit = 0.0001  # D405's default depth unit
    pipeline = FakePipeline(_raw_frames(2, unit), depth_scale=unit)
    config = RealSenseConfig(width=320, height=240, depth_width=200, depth_height=160, align="reproject",
                             depth=SensorDepthConfig(fill_iterations=1))  # fmt: skip
    capture = RealSenseCapture(config, pipeline=pipeline).start()
    assert capture.depth_scale == unit
    frames = list(zip(range(2), capture, strict=False))
    capture.stop()
    assert pipeline.stopped
    expected = _plane_depth(COLOR, np.eye(4))
    depth = frames[1][1].depth_m
    valid = np.isfinite(depth)
    assert np.median(np.abs(depth[valid] - expected[valid])) < 1.5e-3  # the device scale was applied


def test_missing_pyrealsense2_is_named(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "pyrealsense2", None)  # import now raises ImportError
    with pytest.raises(InputError, match=r"pyrealsense2: is not installed; pip install 'aimbot\[realsense\]'"):
        RealSenseCapture(pipeline=FakePipeline([], 0.001)).start()


def test_capture_errors():
    with pytest.raises(InputError, match="align"):
        RealSenseConfig(align="opencv")  # type: ignore[arg-type]
    with pytest.raises(InputError, match="not started"):
        RealSenseCapture(pipeline=FakePipeline([], 0.001)).read()
    with pytest.raises(InputError, match="aligner"):
        frame_from_frameset(_raw_frames(1, 0.001)[0], SensorDepthConfig(), "sdk")
