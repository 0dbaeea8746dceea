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


def read_frames(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.name == "h264"
        assert stream.codec_context.pix_fmt == "yuv420p"
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def test_short_demo_writes_video_and_contact_sheet(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import aimbot.kernels

    monkeypatch.setattr(aimbot.kernels, "compiled_on_disk", lambda *dispatchers: False)  # as on a first run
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


@pytest.mark.slow
def test_default_demo_lifts_the_cube(tmp_path: Path) -> None:
    result = run_demo(DemoConfig(out=tmp_path), progress=False)
    assert result.success
    assert len(read_frames(result.video)) == DemoConfig().steps + 1
