"""PyAV video I/O: RGB (libx264/yuv420p) and 12-bit log-quantised depth (HEVC gray12le)."""

import os
from pathlib import Path

import numpy as np
import pytest

av = pytest.importorskip("av", reason="PyAV is needed for video I/O (pip install aimbot[datasets])")

from aimbot.datasets.episode import DatasetError  # noqa: E402
from aimbot.datasets.video import (  # noqa: E402
    DEPTH_QMAX,
    DepthQuantization,
    VideoCodec,
    concat_videos,
    decode_depth,
    decode_rgb,
    encode_depth,
    encode_rgb,
)

T, H, W = 6, 32, 48


def smooth_frames(n=T, seed=0):
    """Low-frequency colour ramps that survive 4:2:0 subsampling, different per frame."""
    yy, xx = np.mgrid[0:H, 0:W]
    frames = np.empty((n, H, W, 3), np.uint8)
    for t in range(n):
        frames[t, ..., 0] = (xx * 4 + t * 20 + seed * 7) % 256
        frames[t, ..., 1] = (yy * 5 + t * 10) % 256
        frames[t, ..., 2] = 128
    return frames


def test_rgb_roundtrip_read_back_with_pyav(tmp_path):
    frames = smooth_frames()
    path = tmp_path / "rgb.mp4"
    encode_rgb(path, frames, fps=10, codec=VideoCodec(crf=10, gop=2))
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert stream.codec_context.pix_fmt == "yuv420p"
        decoded = [f for f in c.decode(stream)]
        times = [float(f.time) for f in decoded]
        direct = np.stack([f.to_ndarray(format="rgb24") for f in decoded])
    assert direct.shape == frames.shape
    np.testing.assert_allclose(times, np.arange(T) / 10, atol=1e-3)
    assert np.abs(direct.astype(int) - frames).mean() < 3
    np.testing.assert_array_equal(decode_rgb(path), direct)


def test_depth_quantisation_matches_lerobot_formula():
    q = DepthQuantization()
    d = np.array([0.01, 0.5, 1.0, 10.0, 20.0, np.nan, -1.0])
    lo, hi = np.log(0.01 + 3.5), np.log(10.0 + 3.5)
    expected = np.clip(np.rint((np.log(np.clip(d, 0.01, None) + 3.5) - lo) / (hi - lo) * DEPTH_QMAX), 0, DEPTH_QMAX)
    expected[5:] = 0  # holes -> lowest code
    np.testing.assert_array_equal(q.quantize(d), expected.astype(np.uint16))
    back = q.dequantize(q.quantize(d[1:4]))
    step = (np.exp(hi) - np.exp(lo)) / DEPTH_QMAX * 2
    assert np.all(np.abs(back - d[1:4]) < step)
    # code 0 (holes and depth_min) decodes as aimbot's "no reading", or as depth_min on request
    np.testing.assert_array_equal(q.dequantize(q.quantize(d[[0, 5, 6]])), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(q.dequantize(np.array([0]), zero_is_hole=False), [0.01], rtol=1e-6)
    linear = DepthQuantization(depth_min=0.0, depth_max=4.095, use_log=False)
    np.testing.assert_array_equal(linear.quantize(np.array([1.0, 2.0])), [1000, 2000])


def test_depth_video_is_lossless_12bit_hevc(tmp_path):
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.2, 3.0, (T, H, W)).astype(np.float32)
    quant = DepthQuantization(depth_min=0.1, depth_max=4.0)
    path = tmp_path / "depth.mp4"
    encode_depth(path, depth, fps=10, quant=quant)
    with av.open(str(path)) as c:
        stream = c.streams.video[0]
        assert stream.codec_context.name == "hevc"
        assert stream.codec_context.pix_fmt == "gray12le"
        codes = np.stack([f.to_ndarray() for f in c.decode(stream)])
    np.testing.assert_array_equal(codes, quant.quantize(depth))  # lossless codes
    metres = decode_depth(path, quant)
    assert metres.dtype == np.float32 and metres.shape == depth.shape
    assert np.abs(metres - depth).max() < 2e-3


def test_concat_and_range_decode(tmp_path):
    lengths = [3, 5, 2]
    parts, originals = [], []
    for i, n in enumerate(lengths):
        frames = smooth_frames(n, seed=i)
        p = tmp_path / f"part{i}.mp4"
        encode_rgb(p, frames, fps=10, codec=VideoCodec(crf=0))
        parts.append(p)
        originals.append(frames)
    out = tmp_path / "all.mp4"
    starts = concat_videos(parts, out)
    np.testing.assert_allclose(starts, [0.0, 0.3, 0.8], atol=1e-6)
    with av.open(str(out)) as c:
        assert sum(1 for _ in c.decode(video=0)) == sum(lengths)
    for start, n, frames in zip(starts, lengths, originals, strict=True):
        got = decode_rgb(out, start_s=start, end_s=start + n / 10)
        assert got.shape[0] == n
        assert np.abs(got.astype(int) - frames).mean() < 3


def test_undecodable_and_missing_video_name_episode_and_key(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00\x00\x00\x18ftypmp42" + b"garbage" * 100)
    with pytest.raises(DatasetError, match=r"episode 4, key 'image'.*cannot be"):
        decode_rgb(bad, where="ds", episode=4, key="image")
    with pytest.raises(DatasetError, match=r"episode 2, key 'depth'.*missing"):
        decode_depth(tmp_path / "nope.mp4", where="ds", episode=2, key="depth")


def test_truncated_video_is_reported(tmp_path):
    path = tmp_path / "rgb.mp4"
    encode_rgb(path, smooth_frames(), fps=10)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 3])
    with pytest.raises(DatasetError, match=r"episode 0, key 'cam'"):
        decode_rgb(path, where="ds", episode=0, key="cam")


def test_odd_sizes_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="even"):
        encode_rgb(tmp_path / "x.mp4", np.zeros((2, 31, 48, 3), np.uint8), fps=10)


@pytest.mark.parametrize("video", ["depth", "rgb"])
def test_every_frame_is_found_by_its_timestamp_with_longer_keyframe_intervals(tmp_path, video):
    # HEVC's open GOPs and B-frames put a keyframe in decoding order before frames shown earlier than it:
    # the mp4 demuxer seeks by decoding time, so a seek alone can land after the frame asked for.
    n, fps = 40, 20
    path = tmp_path / f"{video}.mp4"
    if video == "depth":
        rng = np.random.default_rng(2)
        depth = (0.3 + 0.05 * np.arange(n)[:, None, None] + rng.uniform(0, 0.01, (n, H, W))).astype(np.float32)
        quant = DepthQuantization()
        encode_depth(path, depth, fps=fps, quant=quant, gop=4)
        expected = quant.dequantize(quant.quantize(depth))
    else:
        encode_rgb(path, smooth_frames(n), fps=fps, codec=VideoCodec(gop=4))
        expected = decode_rgb(path)  # every frame, decoded in order from the start
    decode = decode_depth if video == "depth" else decode_rgb
    for i in range(n):
        got = decode(path, start_s=i / fps, end_s=(i + 1) / fps)
        assert got.shape[0] == 1, f"frame {i}"
        np.testing.assert_array_equal(got[0], expected[i], err_msg=f"frame {i}")
    clip = decode(path, start_s=7 / fps, end_s=19 / fps)
    assert clip.shape[0] == 12


def test_encoders_are_single_threaded_by_default_and_repeat_their_bytes(tmp_path):
    """``VideoCodec.threads`` reaches both encoders (x264 and x265 write their settings into the stream);
    one thread by default, the encoder's choice with 0."""
    import re

    frames = np.random.default_rng(0).integers(0, 256, (6, 128, 128, 3), dtype=np.uint8)
    depth = np.random.default_rng(1).uniform(0.3, 2.0, (6, 128, 128)).astype(np.float32)

    def settings(path):
        data = path.read_bytes()
        return set(re.findall(rb"(?<![-\w])(?:threads|numa-pools|frame-threads)=\w+", data))

    encode_rgb(tmp_path / "a.mp4", frames, 10)
    encode_rgb(tmp_path / "b.mp4", frames, 10)
    assert b"threads=1" in settings(tmp_path / "a.mp4")
    assert (tmp_path / "a.mp4").read_bytes() == (tmp_path / "b.mp4").read_bytes()
    encode_depth(tmp_path / "d.mp4", depth, 10)
    assert {b"numa-pools=none", b"frame-threads=1"} <= settings(tmp_path / "d.mp4")
    encode_rgb(tmp_path / "two.mp4", frames, 10, VideoCodec(threads=2))
    assert b"threads=2" in settings(tmp_path / "two.mp4")
    encode_depth(tmp_path / "d2.mp4", depth, 10, threads=2)
    assert b"numa-pools=2" in settings(tmp_path / "d2.mp4")
    np.testing.assert_array_equal(decode_depth(tmp_path / "d2.mp4"), decode_depth(tmp_path / "d.mp4"))  # lossless
    with pytest.raises(ValueError, match="threads"):
        VideoCodec(threads=-1)


_ENCODE_SCRIPT = """
import os, sys
import numpy as np
from aimbot.datasets.video import VideoCodec, encode_depth, encode_rgb
out, threads, pin = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "pin"
if pin:
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
rng = np.random.default_rng(0)
frames = np.repeat(rng.integers(0, 256, (12, 16, 16, 3), dtype=np.uint8), 8, axis=1).repeat(8, axis=2)
encode_rgb(out + ".rgb.mp4", frames, 10, VideoCodec(threads=threads))
encode_depth(out + ".depth.mp4", rng.uniform(0.3, 2.0, (12, 128, 128)), 10, threads=threads)
"""


@pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs Linux and 2 CPUs to change the cores an encoder may use",
)
def test_the_encoded_bytes_do_not_depend_on_the_cores_available(tmp_path):
    """What a job writes on a 1-core and a many-core node is the same file (one encoder thread by default);
    with the encoders' own thread choice (``threads=0``) it is not, which shows the comparison can fail."""
    import subprocess
    import sys

    def encode(threads: int, pin: bool) -> tuple[bytes, bytes]:
        out = str(tmp_path / f"t{threads}{'pin' if pin else 'all'}")
        subprocess.run([sys.executable, "-c", _ENCODE_SCRIPT, out, str(threads), "pin" if pin else "all"],
                       check=True, timeout=120)  # fmt: skip
        return Path(out + ".rgb.mp4").read_bytes(), Path(out + ".depth.mp4").read_bytes()

    assert encode(1, pin=True) == encode(1, pin=False)
    assert encode(0, pin=True)[0] != encode(0, pin=False)[0]


def test_lossless_depth_repeats_its_bytes_across_processes(tmp_path):
    """Eight encodes of one array, each in its own process, write one file (the docs promise it)."""
    import hashlib
    import subprocess
    import sys

    np.save(tmp_path / "depth.npy", np.random.default_rng(2).uniform(0.2, 3.0, (20, 64, 64)).astype(np.float32))
    script = ("import sys, numpy as np; from aimbot.datasets.video import encode_depth; "
              "encode_depth(sys.argv[2], np.load(sys.argv[1]), 10)")  # fmt: skip
    import aimbot

    env = {**os.environ, "PYTHONPATH": str(Path(aimbot.__file__).resolve().parents[1])}  # this checkout
    digests = set()
    for i in range(8):
        out = tmp_path / f"depth_{i}.mp4"
        subprocess.run([sys.executable, "-c", script, str(tmp_path / "depth.npy"), str(out)], check=True,
                       timeout=120, env=env)  # fmt: skip
        digests.add(hashlib.sha256(out.read_bytes()).hexdigest())
    assert len(digests) == 1


def moving_frames(n: int = 24, size: int = 64) -> np.ndarray:
    """Colour ramps with a block of noise moving across them: enough motion for x264's B-frames and
    macroblock-tree lookahead (the code whose CPU-specific versions differ)."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:size, 0:size]
    frames = np.empty((n, size, size, 3), np.uint8)
    for t in range(n):
        frames[t, ..., 0] = (xx * 4 + t * 9) % 256
        frames[t, ..., 1] = (yy * 3 + t * 5) % 256
        frames[t, ..., 2] = (xx + yy) % 256
        frames[t, 20:40, 10 + t : 30 + t] = rng.integers(0, 256, (20, 20, 3))
    return frames


def test_rgb_video_bytes_are_the_same_on_every_cpu_and_in_every_run(tmp_path):
    """libx264 runs CPU-independent: ``encode_rgb`` writes what x264's plain C code writes (``asm=0``, the
    same on every CPU), in a process whose heap holds other bytes each run (``MALLOC_PERTURB_``: x264's
    AVX-512 code read uninitialised memory, so two runs of one job on an AVX-512 machine differed)."""
    import subprocess
    import sys

    import aimbot
    from aimbot.datasets.video import X264_PARAMS, _encode

    frames = moving_frames()
    np.save(tmp_path / "frames.npy", frames)
    codec = VideoCodec()
    plain_c = tmp_path / "plain_c.mp4"
    options = {"crf": str(codec.crf), "preset": codec.preset, "threads": "1", "x264-params": "asm=0"}
    _encode(plain_c, frames, 10, 64, 64, "libx264", codec.pix_fmt, options, None, "rgb24")
    assert "cpu-independent=1" in X264_PARAMS
    script = "import sys, numpy as np; from aimbot.datasets.video import encode_rgb; " \
             "encode_rgb(sys.argv[2], np.load(sys.argv[1]), 10)"  # fmt: skip
    src = str(Path(aimbot.__file__).resolve().parents[1])
    for perturb in ("", "1", "77", "200"):
        out = tmp_path / f"rgb_{perturb or 'none'}.mp4"
        env = {**os.environ, "PYTHONPATH": src, "MALLOC_PERTURB_": perturb}
        subprocess.run([sys.executable, "-c", script, str(tmp_path / "frames.npy"), str(out)], check=True,
                       timeout=120, env=env)  # fmt: skip
        assert out.read_bytes() == plain_c.read_bytes(), f"MALLOC_PERTURB_={perturb!r}"
