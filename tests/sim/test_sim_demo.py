"""``aimbot demo`` end to end (small and short here; the default run is a slow test), read back with PyAV
and Pillow."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
av = pytest.importorskip("av", reason="PyAV (aimbot[sim]) is not installed")

from PIL import Image  # noqa: E402

from aimbot.sim.demo import DemoConfig, run_demo  # noqa: E402

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


def read_frames(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert stream.codec_context.pix_fmt == "yuv420p"
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def test_short_demo_writes_video_and_contact_sheet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import aimbot.kernels

    monkeypatch.setattr(aimbot.kernels, "compiled_on_disk", lambda *dispatchers: False)  # as on a first run
    monkeypatch.setattr(aimbot.kernels.FIRST_CALLS, "_printed", set())  # not yet said in this process
    config = DemoConfig(width=64, height=48, steps=12, out=tmp_path, sheet_frames=3)
    result = run_demo(config, progress=True)
    err = capsys.readouterr().err
    assert err.startswith("aimbot: compiling the cue kernels once (")  # said before the bar starts
    assert "12/12" in err and "/13" not in err  # the bar counts steps, not the 13 frames
    frames = read_frames(result.video)
    assert len(frames) == config.steps + 1
    # 2x2 grid: raw on top, augmented below; fixed camera left, wrist right.
    assert frames[0].shape == (2 * 48, 2 * 64, 3)
    top, bottom = frames[0][:48].astype(int), frames[0][48:].astype(int)
    assert np.abs(top - bottom).mean() > 0.5  # the cues are there (after lossy coding)
    sheet = np.asarray(Image.open(result.sheet))
    assert sheet.shape[1] == 4 * 64 + 3 * 4  # raw | aug per camera, 4 px gaps
    assert sheet.shape[0] == 16 + 3 * 48 + 2 * 4  # header strip, 3 time steps


def test_a_demo_draws_a_cue_stack(tmp_path: Path) -> None:
    """``aimbot demo --style default+trajectory+axes``: the wrappers' augmenter draws the extras over the core."""
    results = {
        style: run_demo(DemoConfig(width=64, height=48, steps=6, out=tmp_path, sheet_frames=2, style=style), False)
        for style in ("default", "default+trajectory+axes")
    }
    stacked = results["default+trajectory+axes"]
    assert stacked.video.name == "lift_default+trajectory+axes.mp4" and stacked.video.is_file()
    plain, extra = (np.asarray(Image.open(result.sheet)).astype(int) for result in results.values())
    assert plain.shape == extra.shape
    gap, cell = 4, 64
    for column in range(4):  # raw | augmented of each camera, in the rows of t = 0 and t = 6 (lossless PNG)
        left = column * (cell + gap)
        tile_plain, tile_extra = plain[16:, left : left + cell], extra[16:, left : left + cell]
        if column % 2 == 0:  # raw: the same deterministic scene
            assert np.array_equal(tile_plain, tile_extra)
        else:  # augmented: the axes (and the trajectory after the first frame) beside the core cue
            assert (np.abs(tile_plain - tile_extra).max(axis=-1) > 40).sum() >= 10  # 64x48: thin strokes


@pytest.mark.slow
def test_default_demo_lifts_the_cube(tmp_path: Path) -> None:
    result = run_demo(DemoConfig(out=tmp_path), progress=False)
    assert result.success
    assert len(read_frames(result.video)) == DemoConfig().steps + 1


@pytest.mark.libero
def test_demo_on_a_libero_scene(tmp_path: Path) -> None:
    """``aimbot demo --scene libero_spatial:0``: the task's first benchmark initial state in LIBERO, both views
    augmented, the same outputs as the robosuite demo."""
    pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")
    config = DemoConfig(scene="libero_spatial:0", width=64, height=64, steps=3, out=tmp_path, sheet_frames=2)
    result = run_demo(config, progress=False)
    assert result.video.name == "libero_spatial_0_default.mp4"
    frames = read_frames(result.video)
    assert len(frames) == config.steps + 1 and frames[0].shape == (2 * 64, 2 * 64, 3)
    top, bottom = frames[0][:64].astype(int), frames[0][64:].astype(int)
    assert np.abs(top - bottom).mean() > 0.5  # the cues are drawn on the LIBERO images
    assert np.asarray(Image.open(result.sheet)).shape[1] == 4 * 64 + 3 * 4
