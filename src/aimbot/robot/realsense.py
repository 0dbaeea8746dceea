"""Intel RealSense capture: aligned RGB, metric depth and intrinsics per frame (``pyrealsense2``, extra
``realsense``, imported lazily).

Two ways to align depth to colour:
    * ``"sdk"`` (default, as in the paper): ``rs.align(rs.stream.color)`` registers depth to the colour
      image inside librealsense; a remaining size mismatch is resized nearest-neighbour;
    * ``"reproject"``: aimbot reprojects the raw depth with both streams' intrinsics and the
      depth-to-colour extrinsics the device reports (:func:`aimbot.robot.sensor.align_depth_to_color`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from aimbot.errors import fail
from aimbot.robot.sensor import Intrinsics, SensorDepthConfig, sensor_depth

AlignMode = Literal["sdk", "reproject"]


@dataclass(frozen=True)
class RealSenseConfig:
    """Which streams to open and how to align them.

    Attributes:
        serial: device serial number (``None``: the first device found).
        width, height, fps: colour and depth stream size and rate (D435/D405: 640x480 at 15 or 30 Hz).
        depth_width, depth_height: depth stream size when it differs from colour (``None``: same).
        align: ``"sdk"`` or ``"reproject"`` (see the module docstring).
        depth: scale override, valid range and hole filling; its ``depth_scale`` is replaced by the
            device's own unless ``use_device_scale`` is False.
        use_device_scale: read the depth scale from the device (``first_depth_sensor().get_depth_scale()``).
        timeout_ms: how long to wait for a frame.
    """

    serial: str | None = None
    width: int = 640
    height: int = 480
    fps: int = 15
    depth_width: int | None = None
    depth_height: int | None = None
    align: AlignMode = "sdk"
    depth: SensorDepthConfig = SensorDepthConfig()
    use_device_scale: bool = True
    timeout_ms: int = 5000

    def __post_init__(self) -> None:
        if self.align not in ("sdk", "reproject"):
            raise fail("align", f"is {self.align!r}", 'use "sdk" (rs.align) or "reproject"')


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One aligned RGB-D frame.

    Attributes:
        rgb: ``(H, W, 3)`` uint8 RGB.
        depth_m: ``(H, W)`` float32 metric z-depth aligned to ``rgb``, NaN where there is no reading.
        intrinsics: the colour stream's intrinsics (``intrinsics.K`` is the ``(3, 3)`` matrix).
        timestamp_ms: the device timestamp of the colour frame.
        frame_number: the colour frame's number.
    """

    rgb: NDArray[np.uint8]
    depth_m: NDArray[np.float32]
    intrinsics: Intrinsics
    timestamp_ms: float
    frame_number: int

    @property
    def K(self) -> NDArray[np.float64]:  # noqa: N802 - the paper's symbol
        """The ``(3, 3)`` colour intrinsics."""
        return self.intrinsics.K


def _import_realsense() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise fail("pyrealsense2", "is not installed", "pip install 'aimbot[realsense]' (or pyrealsense2)") from None
    return rs


def color_from_depth_matrix(extrinsics: Any) -> NDArray[np.float64]:
    """The ``(4, 4)`` ``color_from_depth`` from a ``pyrealsense2.extrinsics`` (depth profile -> colour).

    Convention:
        librealsense stores ``rotation`` as 9 floats in column-major order and ``translation`` in metres;
        the transform maps depth-camera points to colour-camera points.
    """
    out = np.eye(4)
    out[:3, :3] = np.asarray(extrinsics.rotation, dtype=np.float64).reshape(3, 3).T
    out[:3, 3] = np.asarray(extrinsics.translation, dtype=np.float64)
    return out


def frame_from_frameset(
    frames: Any, depth_config: SensorDepthConfig, align: AlignMode, aligner: Any = None
) -> RGBDFrame:
    """Turn one ``pyrealsense2`` frameset (colour + depth) into an :class:`RGBDFrame`.

    Args:
        frames: a ``rs.composite_frame`` (or any object with the same methods).
        depth_config: depth scale, range and hole filling.
        align: ``"sdk"``: ``aligner.process(frames)`` first (an ``rs.align``); ``"reproject"``: aimbot
            reprojects with the streams' intrinsics and extrinsics.
        aligner: the ``rs.align`` object for ``"sdk"``.
    """
    if align == "sdk":
        if aligner is None:
            raise fail("aligner", 'is None with align="sdk"', "pass rs.align(rs.stream.color)")
        frames = aligner.process(frames)
    color = frames.get_color_frame()
    depth = frames.get_depth_frame()
    if not color or not depth:
        raise fail(
            "frames",
            "lack a colour or a depth frame",
            "enable both streams (rs.stream.color, rs.stream.depth)",
        )
    color_profile = color.get_profile().as_video_stream_profile()
    depth_profile = depth.get_profile().as_video_stream_profile()
    color_intrinsics = Intrinsics.from_realsense(color_profile.get_intrinsics())
    rgb = np.asanyarray(color.get_data())
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise fail("color stream", f"delivers {rgb.shape} {rgb.dtype}", "enable it as rs.format.rgb8")
    raw = np.asanyarray(depth.get_data())
    if align == "reproject":
        depth_m = sensor_depth(
            raw,
            color_intrinsics,
            depth_config,
            depth_intrinsics=Intrinsics.from_realsense(depth_profile.get_intrinsics()),
            color_from_depth=color_from_depth_matrix(depth_profile.get_extrinsics_to(color_profile)),
        )
    else:
        depth_m = sensor_depth(raw, color_intrinsics, depth_config)
    return RGBDFrame(
        rgb=np.array(rgb),
        depth_m=depth_m,
        intrinsics=color_intrinsics,
        timestamp_ms=float(color.get_timestamp()),
        frame_number=int(color.get_frame_number()),
    )


class RealSenseCapture:
    """Read aligned RGB + metric depth + intrinsics from a RealSense camera.

    ``pipeline`` may be given to drive a recorded or mocked pipeline (any object with ``start(config)``
    returning a profile and ``wait_for_frames(timeout_ms)``, ``stop()``); by default ``rs.pipeline()``.

    Use as a context manager (``with RealSenseCapture(cfg) as cam: frame = cam.read()``) or iterate.
    """

    def __init__(self, config: RealSenseConfig = RealSenseConfig(), *, pipeline: Any = None, aligner: Any = None):
        self.config = config
        self._pipeline = pipeline
        self._aligner = aligner
        self._depth_config = config.depth
        self._started = False

    def start(self) -> RealSenseCapture:
        """Configure the streams and start the pipeline; reads the device's depth scale."""
        rs = _import_realsense()
        cfg = self.config
        if self._pipeline is None:
            self._pipeline = rs.pipeline()
        rs_config = rs.config()
        if cfg.serial is not None:
            rs_config.enable_device(cfg.serial)
        rs_config.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        rs_config.enable_stream(
            rs.stream.depth,
            cfg.depth_width or cfg.width,
            cfg.depth_height or cfg.height,
            rs.format.z16,
            cfg.fps,
        )
        profile = self._pipeline.start(rs_config)
        self._started = True
        if cfg.use_device_scale:
            scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
            self._depth_config = replace(cfg.depth, depth_scale=scale)
        if cfg.align == "sdk" and self._aligner is None:
            self._aligner = rs.align(rs.stream.color)
        return self

    @property
    def depth_scale(self) -> float:
        """Metres per depth count in use (the device's once started)."""
        return self._depth_config.depth_scale

    def read(self) -> RGBDFrame:
        """Wait for the next frameset and return it aligned."""
        if not self._started:
            raise fail("RealSenseCapture", "is not started", "call start() or use it in a with block")
        frames = self._pipeline.wait_for_frames(self.config.timeout_ms)
        return frame_from_frameset(frames, self._depth_config, self.config.align, self._aligner)

    def stop(self) -> None:
        """Stop the pipeline."""
        if self._started:
            self._pipeline.stop()
            self._started = False

    def __iter__(self) -> Iterator[RGBDFrame]:
        while self._started:
            yield self.read()

    def __enter__(self) -> RealSenseCapture:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
