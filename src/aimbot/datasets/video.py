"""Video encoding and decoding with PyAV: RGB (libx264, yuv420p) and 12-bit depth (HEVC gray12le).

Depth follows LeRobot v3.0's depth-video convention: metric depth is quantised to 12-bit codes
``q in [0, 4095]``, logarithmically by default,

    q = rint(4095 * (log(d + shift) - log(d_min + shift)) / (log(d_max + shift) - log(d_min + shift)))

(linearly, ``q = rint(4095 * (d - d_min) / (d_max - d_min))``, with ``use_log=False``), clipped to
``[0, 4095]``, and stored as ``gray12le`` frames encoded losslessly with libx265
(``x265-params=lossless=1``). ``info.json`` records ``video.depth_min``, ``video.depth_max``,
``video.shift`` and ``video.use_log`` (metres) beside ``is_depth_map: true``. Holes (non-finite or
``<= 0`` depth) are stored as code 0 and decoded as 0.0 (aimbot's "no reading"; LeRobot's own
decoder returns ``depth_min`` for code 0).

PyAV's bundled FFmpeg (PyAV 12+) ships libx265 with ``gray12le`` support, so no fallback codec is
needed; :func:`encode_depth` raises a :class:`DatasetError` if the local build lacks it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.datasets.episode import DatasetError, dataset_error

DEPTH_QMAX = 4095  # 12-bit codes

#: libx264's own parameters for RGB video. ``cpu-independent``: the same bytes on every CPU and in every run, at
#: no measurable cost (40 frames at 256x256: 78-85 ms, 78-79 ms without). Without it x264 picks its code by the
#: CPU (the bytes then differ between kinds of CPU), and the AVX-512 code of the x264 in PyAV 18 (FFmpeg 8.1)
#: reads uninitialised memory: on an AMD EPYC with AVX-512 two runs of one job wrote RGB videos that differed
#: from one frame to the next keyframe (the bytes changed with ``MALLOC_PERTURB_``).
X264_PARAMS = "cpu-independent=1"


@dataclass(frozen=True)
class VideoCodec:
    """RGB video encoder settings.

    Attributes:
        codec: FFmpeg encoder name (``libx264``).
        pix_fmt: stored pixel format (``yuv420p``: what LeRobot and most players read).
        crf: constant rate factor (lower = better; 0 with libx264 is lossless in YUV, still lossy
            through the yuv420p chroma subsampling).
        gop: keyframe interval in frames (``None``: the encoder's default); small values make
            seeking to an episode inside a long v3.0 file cheaper.
        preset: x264 speed preset.
        threads: encoder threads per video, for the RGB and the depth encoder (``0``: the encoder's own
            choice, about one per core). One by default: the dataset job runs episodes in parallel
            worker processes, and at robot-camera sizes a threaded encoder spends more CPU on its threads
            than it saves (40 frames at 128x128: libx264 47 ms CPU and 43 ms wall threaded, 29 / 29 ms
            single-threaded; at 256-512 px single-threaded is still no slower), while N workers with
            threaded encoders oversubscribe the cores. Single-threaded encoders also give the same
            bytes on every machine, whatever its core count; libx264 also runs CPU-independent
            (:data:`X264_PARAMS`), so they do on every kind of CPU and in every run.
    """

    codec: str = "libx264"
    pix_fmt: str = "yuv420p"
    crf: int = 23
    gop: int | None = None
    preset: str = "medium"
    threads: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.threads, bool) or not isinstance(self.threads, int) or self.threads < 0:
            raise ValueError(f"threads: expected an integer >= 0 (0: the encoder's choice), got {self.threads!r}")

    def info(self) -> dict[str, Any]:
        """The ``video.*`` entries LeRobot's ``info.json`` carries for a feature with this codec."""
        name = {"libx264": "h264", "libx265": "hevc"}.get(self.codec, self.codec)
        out: dict[str, Any] = {"video.codec": name, "video.pix_fmt": self.pix_fmt, "video.crf": self.crf}
        if self.gop is not None:
            out["video.g"] = self.gop
        return out


@dataclass(frozen=True)
class DepthQuantization:
    """LeRobot v3.0's 12-bit depth quantisation (all distances in metres)."""

    depth_min: float = 0.01
    depth_max: float = 10.0
    shift: float = 3.5
    use_log: bool = True

    def __post_init__(self) -> None:
        if not self.depth_max > self.depth_min:
            raise ValueError(f"depth_max ({self.depth_max}) must exceed depth_min ({self.depth_min})")
        if self.use_log and self.depth_min + self.shift <= 0:
            raise ValueError("depth_min + shift must be positive for logarithmic quantisation")

    @classmethod
    def from_info(cls, info: dict[str, Any]) -> DepthQuantization:
        """Read ``video.depth_min`` / ``video.depth_max`` / ``video.shift`` / ``video.use_log``
        from a LeRobot feature ``info`` dict (LeRobot's defaults for missing entries)."""
        d = cls()
        return cls(
            depth_min=float(info.get("video.depth_min", d.depth_min)),
            depth_max=float(info.get("video.depth_max", d.depth_max)),
            shift=float(info.get("video.shift", d.shift)),
            use_log=bool(info.get("video.use_log", d.use_log)),
        )

    def info(self) -> dict[str, Any]:
        """The entries recorded in the feature's ``info`` in ``info.json``."""
        return {
            "is_depth_map": True,
            "video.depth_min": self.depth_min,
            "video.depth_max": self.depth_max,
            "video.shift": self.shift,
            "video.use_log": self.use_log,
        }

    def _bounds(self) -> tuple[float, float]:
        if self.use_log:
            return math.log(self.depth_min + self.shift), math.log(self.depth_max + self.shift)
        return self.depth_min, self.depth_max

    def quantize(self, depth_m: np.ndarray) -> np.ndarray:
        """Metric depth ``(..., H, W)`` float metres -> ``uint16`` codes in ``[0, 4095]``.

        Holes (non-finite or ``<= 0``) map to code 0 (``depth_min``).
        """
        d = np.asarray(depth_m, dtype=np.float64)
        d = np.where(np.isfinite(d) & (d > 0), d, self.depth_min)
        lo, hi = self._bounds()
        x = np.log(d + self.shift) if self.use_log else d
        codes = np.rint((x - lo) / (hi - lo) * DEPTH_QMAX)
        return np.clip(codes, 0, DEPTH_QMAX).astype(np.uint16)

    def dequantize(self, codes: np.ndarray, *, zero_is_hole: bool = True) -> np.ndarray:
        """``uint16`` codes -> float32 metres in ``[depth_min, depth_max]`` (inverse of quantize).

        With ``zero_is_hole`` (default) code 0 becomes 0.0, aimbot's "no reading", instead of
        ``depth_min`` as in LeRobot's own dequantisation: holes are stored as code 0 and a real
        reading at ``depth_min`` (1 cm by default) is below any depth camera's range.
        """
        codes = np.asarray(codes)
        lo, hi = self._bounds()
        x = codes.astype(np.float64) * ((hi - lo) / DEPTH_QMAX) + lo
        d = np.exp(x) - self.shift if self.use_log else x
        d = np.clip(d, self.depth_min, self.depth_max)
        if zero_is_hole:
            d[codes == 0] = 0.0
        return d.astype(np.float32)


def _encode(
    path: Path,
    frames: Iterable[Any],
    fps: float,
    width: int,
    height: int,
    codec: str,
    pix_fmt: str,
    options: dict[str, str],
    gop: int | None,
    fmt: str,
) -> None:
    import av

    container = av.open(str(path), mode="w", format="mp4")
    try:
        stream: Any = container.add_stream(codec, rate=Fraction(fps).limit_denominator(1000))
        stream.width = width
        stream.height = height
        stream.pix_fmt = pix_fmt
        if gop is not None:
            stream.codec_context.gop_size = gop
        stream.options = options
        for frame in frames:
            for packet in stream.encode(av.VideoFrame.from_ndarray(frame, format=fmt)):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    finally:
        container.close()


def _x265_threads(threads: int) -> str:
    """x265's own threading parameters for ``threads`` (libavcodec's ``threads`` does not reach x265)."""
    if threads == 0:
        return ""
    pool = "none" if threads == 1 else str(threads)
    return f":pools={pool}:frame-threads=1"


def _check_frames(frames: np.ndarray, ndim: int, what: str) -> None:
    if frames.ndim != ndim or frames.shape[0] == 0:
        raise ValueError(f"{what}: expected a non-empty array with {ndim} axes, got shape {frames.shape}")
    if frames.shape[1] % 2 or frames.shape[2] % 2:
        raise ValueError(f"{what}: height and width must be even for 4:2:0/HEVC video, got {frames.shape[1:3]}")


def encode_rgb(path: str | Path, frames: np.ndarray, fps: float, codec: VideoCodec = VideoCodec()) -> None:
    """Encode RGB frames ``(T, H, W, 3)`` uint8 (H, W even) to an mp4 at ``fps`` frames/s.

    Frame ``i`` gets presentation time ``i / fps`` seconds (what LeRobot's ``timestamp`` expects).
    """
    frames = np.ascontiguousarray(frames)
    _check_frames(frames, 4, "frames")
    if frames.dtype != np.uint8 or frames.shape[3] != 3:
        raise ValueError(f"frames: expected (T, H, W, 3) uint8 RGB, got {frames.shape} {frames.dtype}")
    options = {"crf": str(codec.crf), "preset": codec.preset, "threads": str(codec.threads)}
    if codec.codec == "libx264":
        options["x264-params"] = X264_PARAMS
    elif codec.codec == "libx265":
        options["x265-params"] = "log-level=error" + _x265_threads(codec.threads)
    _encode(
        Path(path),
        frames,
        fps,
        frames.shape[2],
        frames.shape[1],
        codec.codec,
        codec.pix_fmt,
        options,
        codec.gop,
        "rgb24",
    )


def encode_depth(
    path: str | Path,
    depth_m: np.ndarray,
    fps: float,
    quant: DepthQuantization = DepthQuantization(),
    gop: int | None = None,
    threads: int = 1,
) -> None:
    """Encode metric depth ``(T, H, W)`` (metres, H and W even) as lossless 12-bit HEVC gray12le, with
    ``threads`` encoder threads (``0``: x265's choice; see :class:`VideoCodec`)."""
    import av

    depth_m = np.asarray(depth_m)
    if depth_m.ndim == 4 and depth_m.shape[3] == 1:
        depth_m = depth_m[..., 0]
    _check_frames(depth_m, 3, "depth")
    if "libx265" not in av.codecs_available:
        raise DatasetError("encode_depth: this PyAV build has no libx265 encoder; install PyAV>=12 wheels")
    codes = quant.quantize(depth_m)
    _encode(
        Path(path),
        codes,
        fps,
        depth_m.shape[2],
        depth_m.shape[1],
        "libx265",
        "gray12le",
        # The codes span 0..4095: flagged full range, so decoders that convert to RGB (torchcodec, and so
        # LeRobot's LeRobotDataset) give code / 4095 instead of stretching "limited" 256..3760 and clipping.
        {"x265-params": "lossless=1:log-level=error:range=full" + _x265_threads(threads)},
        gop,
        "gray12le",
    )


def _decode(
    path: Path,
    fmt: str,
    where: str,
    episode: int | None,
    key: str | None,
    start_s: float | None,
    end_s: float | None,
) -> np.ndarray:
    """The frames in ``[start_s, end_s)`` stacked, ``(T, H, W, ...)`` in pixel format ``fmt``; raises
    :class:`DatasetError` when the file is missing, undecodable or has no frame in the range."""
    import av

    if not path.exists():
        raise dataset_error(where, episode, key, f"video file {path} is missing")
    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as e:
        raise dataset_error(where, episode, key, f"video {path} cannot be opened ({e})") from e
    try:
        if not container.streams.video:
            raise dataset_error(where, episode, key, f"video {path} has no video stream")
        stream = container.streams.video[0]
        time_base = float(stream.time_base or Fraction(1, 90000))
        frame_s = 1.0 / float(stream.average_rate or 30)
        if start_s is None or start_s <= 0:
            frames = _decode_range(container, stream, fmt, start_s, end_s, frame_s, late_ok=True)
        else:
            # The mp4 demuxer seeks to the last keyframe whose *decoding* time is at or before the target.
            # With B-frames a keyframe is decoded before frames shown earlier than it (HEVC's open GOPs:
            # its leading pictures, which the decoder drops after a seek), so that keyframe can come after
            # start_s and the frame asked for never comes out: seek again further back until it does.
            back_s = 0.0
            while True:
                target_s = max(start_s - back_s, 0.0)
                container.seek(int(target_s / time_base), stream=stream, backward=True, any_frame=False)
                late = _decode_range(container, stream, fmt, start_s, end_s, frame_s, late_ok=target_s == 0.0)
                if late is not None:
                    frames = late
                    break
                back_s = max(2 * back_s, frame_s)
    except av.error.FFmpegError as e:
        raise dataset_error(where, episode, key, f"video {path} cannot be decoded ({e})") from e
    finally:
        container.close()
    if not frames:
        raise dataset_error(where, episode, key, f"video {path} has no frames in the requested range")
    return np.stack(frames)


def _decode_range(
    container: Any,
    stream: Any,
    fmt: str,
    start_s: float | None,
    end_s: float | None,
    frame_s: float,
    late_ok: bool,
) -> list[np.ndarray] | None:
    """The frames shown in ``[start_s, end_s)``, decoded from where the container stands; None when the
    first frame decoded comes after ``start_s`` (a seek landed too late) unless ``late_ok``."""
    half = 0.5 * frame_s
    frames = []
    first = True
    for frame in container.decode(stream):
        t = float(frame.time) if frame.time is not None else 0.0
        if first and not late_ok and start_s is not None and t >= start_s + half:
            return None
        first = False
        if start_s is not None and t < start_s - half:
            continue
        if end_s is not None and t >= end_s - half:
            break
        frames.append(frame.to_ndarray(format=fmt))
    return frames


def decode_rgb(
    path: str | Path,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    where: str = "video",
    episode: int | None = None,
    key: str | None = None,
) -> np.ndarray:
    """Decode an RGB video to ``(T, H, W, 3)`` uint8.

    ``start_s``/``end_s`` select the frames with presentation time in ``[start_s, end_s)`` seconds
    (LeRobot v3.0's ``from_timestamp``/``to_timestamp``). Raises :class:`DatasetError` naming
    ``where``, ``episode`` and ``key`` if the file is missing, undecodable or yields no frame.
    """
    return _decode(Path(path), "rgb24", where, episode, key, start_s, end_s)


def decode_depth(
    path: str | Path,
    quant: DepthQuantization = DepthQuantization(),
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    where: str = "video",
    episode: int | None = None,
    key: str | None = None,
) -> np.ndarray:
    """Decode a 12-bit depth video to ``(T, H, W)`` float32 metres (see :func:`decode_rgb`)."""
    return quant.dequantize(_decode(Path(path), "gray12le", where, episode, key, start_s, end_s))


def concat_videos(parts: list[Path], out: Path) -> list[float]:
    """Concatenate mp4 files encoded with identical settings into ``out`` without re-encoding.

    Packets are copied with their timestamps shifted by the running duration. Returns the start
    time (seconds) of each part in ``out``. Used to pack per-episode videos into LeRobot v3.0
    multi-episode files.
    """
    import av

    starts: list[float] = []
    dst = av.open(str(out), mode="w", format="mp4")
    try:
        first = av.open(str(parts[0]))
        out_stream = dst.add_stream_from_template(first.streams.video[0])
        first.close()
        offset = 0  # in out_stream time base units (set after the first mux)
        offset_s = 0.0
        for part in parts:
            src = av.open(str(part))
            try:
                stream = src.streams.video[0]
                tb = float(stream.time_base or 0)
                starts.append(offset_s)
                end = 0
                for packet in src.demux(stream):
                    if packet.dts is None:
                        continue
                    duration = packet.duration or 0
                    end = max(end, (packet.pts or 0) + duration)
                    packet.pts = (packet.pts or 0) + offset
                    packet.dts = packet.dts + offset
                    packet.stream = out_stream
                    dst.mux(packet)
                offset += end
                offset_s = float(offset * tb)
            finally:
                src.close()
    finally:
        dst.close()
    return starts
