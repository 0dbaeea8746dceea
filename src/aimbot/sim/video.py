"""Episode videos (PyAV, H.264) and contact sheets (PNG) of RGB frames."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.errors import fail


def tile(rows: Sequence[Sequence[np.ndarray]], gap: int = 0) -> np.ndarray:
    """One image from a grid of equally tall ``(H, W, 3)`` uint8 images, ``gap`` black pixels between cells.

    Convention:
        Top-down images; row ``i`` of ``rows`` is drawn above row ``i + 1``, cells left to right. Row heights
        may differ between rows but not within one; rows are padded on the right to the widest.
    """
    strips = []
    for r, row in enumerate(rows):
        if not row:
            raise fail(f"rows[{r}]", "is empty", "pass at least one image per row")
        height = row[0].shape[0]
        cells: list[np.ndarray] = []
        for c, image in enumerate(row):
            if image.ndim != 3 or image.shape[0] != height or image.shape[2] != 3 or image.dtype != np.uint8:
                raise fail(f"rows[{r}][{c}]", f"has shape {image.shape} and dtype {image.dtype}",
                           f"pass (H={height}, W, 3) uint8 RGB images")  # fmt: skip
            if cells and gap:
                cells.append(np.zeros((height, gap, 3), np.uint8))
            cells.append(image)
        strips.append(np.concatenate(cells, axis=1))
    width = max(s.shape[1] for s in strips)
    padded = []
    for i, strip in enumerate(strips):
        if i and gap:
            padded.append(np.zeros((gap, width, 3), np.uint8))
        padded.append(np.pad(strip, ((0, 0), (0, width - strip.shape[1]), (0, 0))))
    return np.concatenate(padded, axis=0)


class VideoWriter:
    """Write ``(H, W, 3)`` uint8 RGB frames to an H.264 mp4 (libx264, yuv420p) with PyAV.

    Frames must all have the frame size of the first one; odd sizes are padded by one black row/column
    (yuv420p needs even sizes). Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path: str | Path, fps: float = 20.0, crf: int = 20) -> None:
        import av

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._container: Any = av.open(str(self.path), mode="w")
        self._stream = self._container.add_stream("libx264", rate=int(round(fps)))
        self._stream.pix_fmt = "yuv420p"
        self._stream.options = {"crf": str(crf)}
        self._size: tuple[int, int] | None = None
        self.frames_written = 0

    def write(self, frame: np.ndarray) -> None:
        """Append one ``(H, W, 3)`` uint8 RGB frame (top-down)."""
        import av

        image = np.asarray(frame)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise fail("frame", f"has shape {image.shape} and dtype {image.dtype}", "pass (H, W, 3) uint8 RGB")
        if self._size is None:
            self._size = image.shape[0], image.shape[1]
            self._stream.height = image.shape[0] + image.shape[0] % 2
            self._stream.width = image.shape[1] + image.shape[1] % 2
        if (image.shape[0], image.shape[1]) != self._size:
            raise fail("frame", f"is {image.shape[:2]} after frames of {self._size}", "keep one frame size")
        padded = np.pad(image, ((0, image.shape[0] % 2), (0, image.shape[1] % 2), (0, 0)))
        video_frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(padded), format="rgb24")
        for packet in self._stream.encode(video_frame):
            self._container.mux(packet)
        self.frames_written += 1

    def close(self) -> None:
        """Flush the encoder and close the file."""
        if self._container is None:
            return
        if self._size is not None:
            for packet in self._stream.encode():
                self._container.mux(packet)
        self._container.close()
        self._container = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_video(path: str | Path, frames: Iterable[np.ndarray], fps: float = 20.0) -> int:
    """Write RGB frames to an H.264 mp4 at ``path``; returns the number of frames written."""
    with VideoWriter(path, fps=fps) as writer:
        for frame in frames:
            writer.write(frame)
        return writer.frames_written


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Save an ``(H, W, 3)`` uint8 RGB image as PNG (Pillow); returns the path."""
    from PIL import Image

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.ascontiguousarray(image)).save(target, format="PNG")
    return target
