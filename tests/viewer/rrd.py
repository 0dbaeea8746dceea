"""Read an .rrd file back with rerun's own reader (``rerun.chunk.RrdReader``): per entity, the rows logged on the
``frame`` timeline (or statically) and their components as numpy arrays."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class Recording:
    """Rows by ``(entity, archetype:component)``: ``[(frame or None for static, value), ...]`` sorted by frame."""

    rows: dict[tuple[str, str], list[tuple[int | None, Any]]] = field(default_factory=dict)

    def values(self, entity: str, component: str, static: bool = False) -> list[Any]:
        found = self.rows.get((entity, component))
        assert found, f"{entity} has no {component} (has {sorted(c for e, c in self.rows if e == entity)})"
        return [value for frame, value in found if (frame is None) == static]

    def frames(self, entity: str) -> list[int]:
        components = sorted({c for e, c in self.rows if e == entity and not c.startswith("rerun.")})
        assert components, f"no entity {entity} (entities: {sorted({e for e, _ in self.rows})})"
        return sorted({frame for frame, _ in self.rows[(entity, components[0])] if frame is not None})

    def _image(self, entity: str, archetype: str) -> np.ndarray:
        import rerun as rr

        frames = []
        for buffer, fmt in zip(self.values(entity, f"{archetype}:buffer"), self.values(entity, f"{archetype}:format"),
                               strict=True):  # fmt: skip
            name = rr.ChannelDatatype(fmt[0]["channel_datatype"]).name  # U8, U16, F32, ...
            dtype = np.dtype({"U": "uint", "I": "int", "F": "float"}[name[0]] + name[1:])
            pixels = np.frombuffer(bytes(buffer[0]), dtype=dtype)
            frames.append(pixels.reshape(fmt[0]["height"], fmt[0]["width"], -1).squeeze(-1) if archetype ==
                          "DepthImage" else pixels.reshape(fmt[0]["height"], fmt[0]["width"], -1))  # fmt: skip
        return np.stack(frames)

    def images(self, entity: str) -> np.ndarray:
        """``(T, H, W, C)`` of an ``Image`` entity."""
        return self._image(entity, "Image")

    def depth(self, entity: str) -> tuple[np.ndarray, float]:
        """``(T, H, W)`` of a ``DepthImage`` entity and its ``meter``."""
        return self._image(entity, "DepthImage"), float(self.values(entity, "DepthImage:meter")[0][0])

    def transform(self, entity: str, static: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Translation ``(3,)`` and matrix ``(3, 3)`` of the (first) ``Transform3D`` row."""
        translation = np.asarray(self.values(entity, "Transform3D:translation", static)[0][0])
        matrix = np.asarray(self.values(entity, "Transform3D:mat3x3", static)[0][0]).reshape(3, 3).T  # column-major
        return translation, matrix

    def per_frame_transforms(self, entity: str) -> np.ndarray:
        """``(T, 3)`` translations of a per-frame ``Transform3D``."""
        return np.array([value[0] for value in self.values(entity, "Transform3D:translation")])

    def pinhole(self, entity: str) -> tuple[np.ndarray, np.ndarray]:
        """``image_from_camera`` ``(3, 3)`` and resolution ``(2,)`` of a static ``Pinhole``."""
        K = np.asarray(self.values(entity, "Pinhole:image_from_camera", static=True)[0][0]).reshape(3, 3).T
        return K, np.asarray(self.values(entity, "Pinhole:resolution", static=True)[0][0])

    def line_strip(self, entity: str) -> np.ndarray:
        """``(N, 3)`` points of a static one-strip ``LineStrips3D``."""
        return np.asarray(self.values(entity, "LineStrips3D:strips", static=True)[0][0])

    def points(self, entity: str) -> np.ndarray:
        """``(T, 3)``: the one point of a per-frame ``Points3D``."""
        return np.array([value[0] for value in self.values(entity, "Points3D:positions")])

    def scalars(self, entity: str) -> list[float]:
        return [value[0] for value in self.values(entity, "Scalars:scalars")]

    def text(self, entity: str) -> str:
        return str(self.values(entity, "TextDocument:text", static=True)[0][0])


def read_rrd(path: str | Path) -> Recording:
    """Every chunk of the first recording in ``path`` (``rerun.chunk.RrdReader``) as a :class:`Recording`."""
    from rerun.chunk import RrdReader

    recording = Recording()
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        frames = batch.column("frame").to_pylist() if "frame" in batch.schema.names else [None] * batch.num_rows
        for name in batch.schema.names:
            if name in ("frame", "log_time") or name.startswith("rerun."):
                continue
            rows = recording.rows.setdefault((chunk.entity_path, name), [])
            rows += [(frame, value) for frame, value in zip(frames, batch.column(name).to_pylist(), strict=True)
                     if value is not None]  # fmt: skip
    for rows in recording.rows.values():
        rows.sort(key=lambda row: -1 if row[0] is None else row[0])
    return recording
