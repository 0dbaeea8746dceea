"""A data-loader transform that draws the cues on the fly from stored depth and camera features.

:class:`DrawCues` is a frozen dataclass: picklable (DataLoader worker processes), hashable, and a
plain callable on a dict of tensors, the way LeRobot (``LeRobotDataset(..., image_transforms=...)``
takes images only, so apply it to the sample: wrap the dataset or the collate function), openpi and
torchvision-v2 pipelines pass samples around. It takes one sample or a collated batch (any leading axes:
``(B,)``, or ``(B, T)`` for stacked time steps) on any device, e.g. on the GPU right after collation.

    from aimbot.torch import CameraFeatures, DrawCues, EndEffectorFeatures
    draw = DrawCues(
        cameras=(
            CameraFeatures("observation.images.agentview", "observation.images.agentview_depth",
                           K="observation.agentview.K", cam_from_world="observation.agentview.cam_from_world"),
            CameraFeatures("observation.images.wrist", "observation.images.wrist_depth", kind="wrist",
                           K="observation.wrist.K", ee_from_cam="observation.wrist.ee_from_cam"),
        ),
        ee=EndEffectorFeatures(position="observation.state[0:3]", rotation="observation.state[3:6]",
                               rotation_format="axis_angle", is_open="observation.state[6:8]",
                               open_threshold=0.06, gripper_width_m="observation.state[6:8]"),
        style="default",
        drop_depth=True,
    )
    sample = draw(sample)          # or draw(batch), e.g. batch moved to the GPU first

Feature references are keys of the sample, optionally followed by a slice of its last axis:
``"observation.state[0:3]"``, ``"observation.state[7]"``. Camera matrices may instead be given as
constants (nested sequences) for cameras that never move.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from aimbot.camera import Camera
from aimbot.draw import check_rgb
from aimbot.end_effector import EndEffector
from aimbot.errors import InputError, fail
from aimbot.render import render_view
from aimbot.style import Style
from aimbot.torch.cues import (
    CameraBatch,
    EndEffectorBatch,
    channels_last_of,
    check_finite_rows,
    cue_layer,
    render,
    unjittered,
)
from aimbot.torch.geometry import axis_angle_to_matrix, invert_rigid, quat_to_matrix, rigid_transform
from aimbot.torch.jitter import jittered, sample_keys
from aimbot.torch.raster import dense_elements
from aimbot.trace import ViewKind, check_view_kind

RotationFormat = Literal["quat_xyzw", "quat_wxyz", "axis_angle", "matrix"]
_REFERENCE = re.compile(r"^(?P<key>.+?)(\[(?P<start>-?\d*)(?P<colon>:)?(?P<stop>-?\d*)\])?$")
Matrix = tuple[tuple[float, ...], ...]
FeatureOrMatrix = str | Matrix | None


def _matrix_or_key(value: Any, name: str, shape: tuple[int, int]) -> FeatureOrMatrix:
    """A feature reference as is, or a constant matrix as nested tuples (hashable, picklable)."""
    if value is None or isinstance(value, str):
        return value
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise fail(name, f"has shape {array.shape}", f"pass a feature key or a constant {shape} matrix")
    if not np.isfinite(array).all():
        raise fail(name, "holds NaN or infinity", "pass a feature key or a constant matrix of finite values")
    return tuple(tuple(float(x) for x in row) for row in array)


def select(sample: Mapping[str, Any], reference: str, leading: tuple[int, ...]) -> torch.Tensor:
    """The values of ``reference`` (``"key"``, ``"key[i]"`` or ``"key[a:b]"``) as ``(*leading, D)``.

    The slice applies to the feature's last axis; a scalar per frame becomes ``D = 1``.
    """
    match = _REFERENCE.match(reference)
    if match is None or match["key"] not in sample:
        key = reference if match is None else match["key"]
        raise fail(reference, f"names no feature of the sample (key {key!r})", f"use one of {', '.join(sample)}")
    value = sample[match["key"]]
    tensor = value if isinstance(value, torch.Tensor) else torch.as_tensor(np.asarray(value))
    if tuple(tensor.shape[: len(leading)]) != leading:
        raise fail(reference, f"has shape {tuple(tensor.shape)}", f"pass one value per image, leading axes {leading}")
    tensor = tensor.reshape(*leading, -1)
    if match["start"] is None and match["colon"] is None:
        return tensor
    start = int(match["start"]) if match["start"] else None
    if match["colon"] is None:
        if start is None:
            raise fail(reference, "has an empty index", 'write "key[i]" or "key[a:b]"')
        return tensor[..., start : (start + 1) or None]
    stop = int(match["stop"]) if match["stop"] else None
    return tensor[..., start:stop]


@dataclass(frozen=True)
class CameraFeatures:
    """Where one camera's image, depth and geometry live in a sample.

    Convention:
        ``K`` ``(3, 3)`` (or its 9 values row-major) in pixels of the stored image; ``cam_from_world``
        ``(4, 4)`` (or 16 values) rigid, metres, OpenCV axes; for a camera on the wrist, ``ee_from_cam``
        instead: the camera's pose in the end-effector frame, so ``cam_from_world =
        inverse(world_from_ee @ ee_from_cam)`` with the true (not misaligned) pose. Depth: metric
        z-depth (metres, or integer units times ``depth_scale``), ``(H, W)``, ``(1, H, W)`` or ``(H, W, 1)``.

    Attributes:
        image: key of the RGB image, ``(3, H, W)`` float in ``[0, 1]`` (LeRobot) or ``(H, W, 3)`` /
            ``(3, H, W)`` uint8.
        depth: key of the depth image aligned to it.
        kind: ``"fixed"`` (shooting line) or ``"wrist"`` (reticle).
        K: feature reference, or the constant matrix of a camera that never changes.
        cam_from_world: feature reference or constant; exactly one of it and ``ee_from_cam``.
        ee_from_cam: feature reference or constant.
        depth_scale: metres per unit of integer depth (and a factor on float depth when given).
    """

    image: str
    depth: str
    kind: ViewKind = "fixed"
    K: FeatureOrMatrix = None
    cam_from_world: FeatureOrMatrix = None
    ee_from_cam: FeatureOrMatrix = None
    depth_scale: float | None = None

    def __post_init__(self) -> None:
        check_view_kind(self.kind, "CameraFeatures.kind")
        if self.K is None:
            raise fail("CameraFeatures.K", "is missing", "pass the key of the intrinsics feature or the 3x3 matrix")
        object.__setattr__(self, "K", _matrix_or_key(self.K, "CameraFeatures.K", (3, 3)))
        for name in ("cam_from_world", "ee_from_cam"):
            object.__setattr__(self, name, _matrix_or_key(getattr(self, name), f"CameraFeatures.{name}", (4, 4)))
        if (self.cam_from_world is None) == (self.ee_from_cam is None):
            raise fail(
                "CameraFeatures",
                f"{self.image}: gives {'both' if self.cam_from_world is not None else 'neither'} of "
                "cam_from_world and ee_from_cam",
                "give cam_from_world for a camera fixed in the world, ee_from_cam for one on the wrist",
            )


@dataclass(frozen=True)
class EndEffectorFeatures:
    """Where the end-effector pose and the gripper state live in a sample.

    Convention:
        ``position`` is the gripper-frame origin in world coordinates, metres; ``rotation`` that of
        ``world_from_ee`` as a quaternion (``"quat_xyzw"``: robosuite/SciPy, ``"quat_wxyz"``: MuJoCo),
        an axis-angle vector (radians) or a row-major ``(3, 3)`` matrix; or ``world_from_ee`` as one
        ``(4, 4)`` feature instead of both. Gripper: the selected values reduce to one number per frame
        (the value itself, or for several columns, e.g. two finger joints, the sum of their magnitudes);
        the gripper is open where that number is above ``open_threshold`` (below, with
        ``open_if="below"``, for commands like LIBERO's -1 open / +1 close).

    Attributes:
        position, rotation: feature references, e.g. ``"observation.state[0:3]"``.
        rotation_format: how ``rotation`` is stored; required with ``rotation`` (no order is assumed).
        world_from_ee: feature reference of the whole pose (then position and rotation are unused).
        is_open: feature reference of the gripper state.
        open_threshold, open_if: the open rule.
        gripper_width_m: feature reference of the finger opening, metres (grasp-sensing styles).
        jitter_key: feature reference of an integer mixed into the "random" control's per-sample
            noise (e.g. ``"index"``); by default the noise depends on the seed and the pose alone, as
            in the core.
    """

    position: str | None = "observation.state[0:3]"
    rotation: str | None = "observation.state[3:7]"
    rotation_format: RotationFormat | None = None
    world_from_ee: str | None = None
    is_open: str = "observation.state[7]"
    open_threshold: float = 0.5
    open_if: Literal["above", "below"] = "above"
    gripper_width_m: str | None = None
    jitter_key: str | None = None

    def __post_init__(self) -> None:
        formats = ("quat_xyzw", "quat_wxyz", "axis_angle", "matrix")
        if self.rotation_format is None and self.world_from_ee is None:
            raise fail("EndEffectorFeatures.rotation_format", "is missing (no quaternion order is assumed)",
                       f"say how rotation is stored: one of {formats}")  # fmt: skip
        if self.rotation_format is not None and self.rotation_format not in formats:
            raise fail("EndEffectorFeatures.rotation_format", f"is {self.rotation_format!r}", f"use one of {formats}")
        if self.open_if not in ("above", "below"):
            raise fail("EndEffectorFeatures.open_if", f"is {self.open_if!r}", 'use "above" or "below"')
        if self.world_from_ee is None and (self.position is None or self.rotation is None):
            raise fail("EndEffectorFeatures", "has no pose", "give position and rotation, or world_from_ee")

    @property
    def stored_rotation(self) -> RotationFormat:
        """``rotation_format``, which construction checked is given wherever ``rotation`` is read."""
        assert self.rotation_format is not None
        return self.rotation_format

    def selected(
        self, sample: Mapping[str, Any], leading: tuple[int, ...]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """``(raw pose values (N, D), gripper (N,), width (N,) or None, key (N,) or None)`` of the
        ``N = prod(leading)`` frames, as stored: the pose values are the 16 of ``world_from_ee``, or the 3
        position values then the rotation's."""

        def values(reference: str) -> torch.Tensor:
            selected = select(sample, reference, leading)
            flat = selected.reshape(-1, selected.shape[-1])
            check_finite_rows(flat, reference, leading, _FINITE_FIX)
            return flat

        if self.world_from_ee is not None:
            raw = values(self.world_from_ee)
            if raw.shape[-1] != 16:
                raise fail(self.world_from_ee, f"holds {raw.shape[-1]} values per frame", "store 4x4 = 16 values")
        else:
            assert self.position is not None and self.rotation is not None
            position, rotation = values(self.position), values(self.rotation)
            size = {"quat_xyzw": 4, "quat_wxyz": 4, "axis_angle": 3, "matrix": 9}[self.stored_rotation]
            if position.shape[-1] != 3 or rotation.shape[-1] != size:
                raise fail(
                    f"{self.position} / {self.rotation}",
                    f"hold {position.shape[-1]} / {rotation.shape[-1]} values per frame",
                    f"select 3 position values and {size} for {self.rotation_format}",
                )
            raw = torch.cat([position, rotation], dim=-1)
        gripper = _reduce(values(self.is_open))
        width = None if self.gripper_width_m is None else _reduce(values(self.gripper_width_m))
        key = None if self.jitter_key is None else values(self.jitter_key)[:, 0]
        return raw, gripper, width, key

    def opened(self, gripper: Any) -> Any:
        """Whether the gripper is open at ``gripper`` (the reduced value; a tensor or a number)."""
        return gripper > self.open_threshold if self.open_if == "above" else gripper < self.open_threshold

    def read(self, sample: Mapping[str, Any], leading: tuple[int, ...], dtype: torch.dtype, device: torch.device):
        """``(world_from_ee (N, 4, 4), raw pose values (N, D), is_open (N,), width (N,) or None, key (N,) or None)``
        of the ``N = prod(leading)`` frames of a sample or batch, on ``device``."""
        raw, gripper, width, key = self.selected(sample, leading)
        raw = raw.to(device)
        if self.world_from_ee is not None:
            pose = raw.to(dtype).reshape(-1, 4, 4)
        else:
            rotation = raw[:, 3:].to(dtype)
            if self.rotation_format == "axis_angle":
                matrix = axis_angle_to_matrix(rotation)
            elif self.rotation_format == "matrix":
                matrix = rotation.reshape(-1, 3, 3)
            else:
                matrix = quat_to_matrix(rotation, self.stored_rotation[5:])
            pose = rigid_transform(matrix, raw[:, :3].to(dtype))
            # Finite values can still make no rotation: a zero quaternion normalises to NaN.
            check_finite_rows(
                pose, self.rotation or "", leading, "store a rotation of norm > 0", "is no rotation (zero norm)"
            )
        is_open = self.opened(gripper.to(device=device, dtype=dtype))
        width = None if width is None else width.to(device, dtype)
        return pose, raw, is_open, width, None if key is None else key.to(device)

    def end_effector(self, sample: Mapping[str, Any], style: Style) -> EndEffector:
        """The core's end-effector of one sample (no leading axes), as stored (the style decides whether
        the gripper width is read: only grasp sensing needs it)."""
        raw, gripper, width, _ = self.selected(sample, ())
        values = raw[0].double().numpy()
        is_open = bool(self.opened(float(gripper[0])))
        # Only grasp sensing reads the width; the core takes metres >= 0, the engine compares whatever it is.
        width_m = None if width is None or style.grasp is None else max(float(width[0]), 0.0)
        if self.world_from_ee is not None:
            return EndEffector.from_matrix(values.reshape(4, 4), is_open, width_m)
        if self.rotation_format == "axis_angle":
            return EndEffector.from_axis_angle(values[:3], values[3:], is_open, width_m)
        if self.rotation_format == "matrix":
            return EndEffector.from_rotation_matrix(values[:3], values[3:].reshape(3, 3), is_open, width_m)
        return EndEffector(values[:3], values[3:], is_open, self.stored_rotation[5:], width_m)


_FINITE_FIX = "store finite values (repair or drop that sample)"
#: A camera -> the misaligned end-effector poses its cue is drawn for (:meth:`DrawCues._misalignment`).
Misalignment = Callable[[CameraFeatures], torch.Tensor]
#: The key of a camera's cue layer beside its image's key (``DrawCues(output="layer")``).
LAYER_SUFFIX = "_cues"


def _reduce(values: torch.Tensor) -> torch.Tensor:
    """One number per frame: a single column itself, several columns the sum of their magnitudes."""
    return values[:, 0] if values.shape[1] == 1 else values.abs().sum(1)


@dataclass(frozen=True)
class DrawCues:
    """Draw AimBot cues onto the camera images of a sample or a collated batch (returns a new dict).

    Attributes:
        cameras: the cameras to draw on (:class:`CameraFeatures`).
        ee: where the end-effector pose and gripper state are (:class:`EndEffectorFeatures`).
        style: a :class:`aimbot.Style` or a preset name (``aimbot.PRESETS``); for the random control,
            change the jitter seed (``dataclasses.replace``) to draw new misalignments, e.g. per epoch.
        drop_depth: leave the cameras' depth features out of the returned sample.
        inplace: draw into the sample's own image tensors instead of copies (saves copying every image:
            use it where the sample or batch is fresh, as a dataset's ``__getitem__`` or a collate function
            makes it, and nothing else holds it).
        dtype: compute precision of the geometry.
        output: ``"drawn"``: the cues drawn into each camera's image; ``"layer"``: the images left as they
            are and each camera's cues added as a layer of their own under ``image + "_cues"``
            (:data:`LAYER_SUFFIX`): premultiplied RGBA float32 in ``[0, 1]``, four channels in the image's
            layout and leading axes, zero where nothing is drawn (:func:`aimbot.torch.cue_layer`).
    """

    cameras: tuple[CameraFeatures, ...]
    ee: EndEffectorFeatures
    style: Style | str = "default"
    drop_depth: bool = False
    inplace: bool = False
    dtype: torch.dtype = torch.float32
    output: Literal["drawn", "layer"] = "drawn"

    def __post_init__(self) -> None:
        cameras = tuple(self.cameras) if isinstance(self.cameras, Sequence) else (self.cameras,)
        if not cameras or not all(isinstance(c, CameraFeatures) for c in cameras):
            raise fail("DrawCues.cameras", f"is {self.cameras!r}", "pass a tuple of CameraFeatures")
        object.__setattr__(self, "cameras", cameras)
        object.__setattr__(self, "style", Style.resolve(self.style))
        if self.output not in ("drawn", "layer"):
            raise fail("DrawCues.output", f"is {self.output!r}", 'use "drawn" (cues in the images) or "layer"')

    def _output_key(self, camera: CameraFeatures) -> str:
        """Where a camera's result goes: its image's key, or the layer's beside it."""
        return camera.image + LAYER_SUFFIX if self.output == "layer" else camera.image

    def __call__(self, sample: Mapping[str, Any]) -> dict[str, Any]:
        """The sample with cues drawn on every camera's image (same shapes, dtypes and devices), or with
        ``output="layer"`` the images as they are and each camera's cue layer beside them.

        One sample on the CPU (uint8 or float32 images) is drawn by the numba core, view by view into
        the images' own memory (tens of microseconds a view, where the tensor engine's hundreds of small
        operations would cost milliseconds); batches, and samples on other devices, by the tensor engine.
        Both follow the same rules and agree within anti-aliasing rounding (float32 coordinates).
        """
        first = _image(sample, self.cameras[0].image)
        leading = tuple(first.shape[:-3])
        if not leading and all(_core_canvas(_image(sample, camera.image)) for camera in self.cameras):
            return self._draw_by_core(sample)
        device = first.device
        with self._naming_features():
            pose, _, is_open, width, _ = self.ee.read(sample, leading, self.dtype, device)
            misalign = self._misalignment(sample, leading)
        return self._per_camera(
            sample, lambda camera: self._draw_by_engine(sample, camera, leading, pose, is_open, width, misalign)
        )

    def _per_camera(self, sample: Mapping[str, Any], draw: Callable[[CameraFeatures], torch.Tensor]) -> dict[str, Any]:
        """A copy of ``sample`` with ``draw(camera)`` (an image with cues, or a cue layer) put under each
        camera's output key, and its depth dropped when asked; errors inside name the camera's features."""
        out = dict(sample)
        for camera in self.cameras:
            with self._naming_features(camera):
                out[self._output_key(camera)] = draw(camera)
            if self.drop_depth:
                out.pop(camera.depth, None)
        return out

    def _draw_by_engine(
        self,
        sample: Mapping[str, Any],
        camera: CameraFeatures,
        leading: tuple[int, ...],
        pose: torch.Tensor,
        is_open: torch.Tensor,
        width: torch.Tensor | None,
        misalign: Misalignment | None,
    ) -> torch.Tensor:
        """One camera's images ``(*leading, ...)`` with cues drawn by the tensor engine, for the poses
        ``(N, 4, 4)`` and gripper states ``(N,)`` of the ``N = prod(leading)`` frames, misaligned first by the
        style's jitter as the core misaligns them (``misalign``, from :meth:`_misalignment`)."""
        image = _image(sample, camera.image)
        if tuple(image.shape[:-3]) != leading:
            raise fail(camera.image, f"has shape {tuple(image.shape)}", f"pass leading axes {leading} as the others")
        views = image.reshape(-1, *image.shape[-3:])
        depth = _value(sample, camera.depth).to(pose.device)
        depth = depth.reshape(views.shape[0], *depth.shape[len(leading) :])
        K = self._matrix(sample, camera.K, leading, (3, 3), pose.device, self.dtype)
        cam_from_world = self._cam_from_world(sample, camera, leading, pose, pose.device, self.dtype)
        if misalign is not None:
            pose = misalign(camera).to(pose)
        style = unjittered(self.style)
        if self.output == "layer":
            layers = cue_layer(
                depth,
                CameraBatch(K, cam_from_world),
                EndEffectorBatch(pose, is_open, width),
                kind=camera.kind,
                style=style,
                depth_scale=camera.depth_scale,
                channels_last=channels_last_of(views),
                dtype=self.dtype,
            )
            return layers.reshape(*leading, *layers.shape[1:])
        drawn = render(
            views,
            depth,
            CameraBatch(K, cam_from_world),
            EndEffectorBatch(pose, is_open, width),
            kind=camera.kind,
            style=style,
            depth_scale=camera.depth_scale,
            dtype=self.dtype,
            inplace=self.inplace and dense_elements(views) is not None,
        )
        return drawn.reshape(image.shape)

    @contextmanager
    def _naming_features(self, camera: CameraFeatures | None = None) -> Iterator[None]:
        """Errors raised inside, naming an input by its role (``depth: ...``, as the engine and the core name
        them), name the sample's feature instead, and the camera (``... (depth of camera '...'): ...``)."""
        try:
            yield
        except InputError as error:
            role, separator, rest = str(error).partition(": ")
            label = self._feature_labels(camera).get(role) if separator else None
            if label is None:
                raise
            raise type(error)(f"{label}: {rest}") from None

    def _feature_labels(self, camera: CameraFeatures | None) -> dict[str, str]:
        """Role of an input in the engine and the core -> the feature it comes from, as a user wrote it."""
        ee = self.ee
        pose = ee.world_from_ee or f"{ee.position} / {ee.rotation}"
        labels = {
            "world_from_ee": f"{pose} (the end-effector pose)",
            "position": f"{ee.world_from_ee or ee.position} (the end-effector position)",
            "quat": f"{ee.world_from_ee or ee.rotation} (the end-effector rotation)",
            "rotation": f"{ee.world_from_ee or ee.rotation} (the end-effector rotation)",
            "is_open": f"{ee.is_open} (the gripper state)",
            "gripper_width_m": f"{ee.gripper_width_m} (the finger opening)",
        }
        if camera is None:
            return labels
        of_camera = f"of camera {camera.image!r}"

        def feature(value: FeatureOrMatrix, name: str) -> str:
            return value if isinstance(value, str) else f"the constant CameraFeatures.{name}"

        geometry = (
            feature(camera.cam_from_world, "cam_from_world")
            if camera.cam_from_world is not None
            else f"{feature(camera.ee_from_cam, 'ee_from_cam')} and the end-effector pose"
        )
        labels.update(
            images=camera.image,
            rgb=camera.image,
            depth=f"{camera.depth} (the depth {of_camera})",
            depth_scale=f"CameraFeatures.depth_scale {of_camera}",
            K=f"{feature(camera.K, 'K')} (the intrinsics {of_camera})",
            cam_from_world=f"{geometry} (the pose {of_camera})",
            world_from_cam=f"{geometry} (the pose {of_camera})",
        )
        return labels

    def _draw_by_core(self, sample: Mapping[str, Any]) -> dict[str, Any]:
        """:meth:`__call__` for one CPU sample whose images are :func:`_core_canvas`: the numba core draws."""
        style: Style = self.style  # type: ignore[assignment]
        core_style = unjittered(style)
        with self._naming_features():
            ee = self.ee.end_effector(sample, style)
            misalign = self._misalignment(sample, ())
        return self._per_camera(sample, lambda camera: self._draw_sample_view(sample, camera, ee, core_style, misalign))

    def _draw_sample_view(
        self,
        sample: Mapping[str, Any],
        camera: CameraFeatures,
        ee: EndEffector,
        core_style: Style,
        misalign: Misalignment | None,
    ) -> torch.Tensor:
        """One camera's image of one CPU sample with its cue drawn by the numba core, for the end-effector
        ``ee`` as stored, misaligned first by the style's jitter (``misalign``, from :meth:`_misalignment`)."""
        cpu = torch.device("cpu")
        image = _image(sample, camera.image)
        last = channels_last_of(image[None])
        height, width = (image.shape[0], image.shape[1]) if last else (image.shape[1], image.shape[2])
        depth = _value(sample, camera.depth).cpu()
        if depth.ndim == 3 and depth.shape[0] == 1:  # LeRobot's (1, H, W)
            depth = depth[0]
        K = self._matrix(sample, camera.K, (), (3, 3), cpu, torch.float64).numpy().reshape(3, 3)
        if camera.cam_from_world is not None:
            pose = self._matrix(sample, camera.cam_from_world, (), (4, 4), cpu, torch.float64)
            core_camera = Camera(K, pose.numpy().reshape(4, 4), width, height)
        else:
            ee_from_cam = self._matrix(sample, camera.ee_from_cam, (), (4, 4), cpu, torch.float64)
            world_from_cam = ee.world_from_ee @ ee_from_cam.numpy().reshape(4, 4)
            core_camera = Camera.from_world_from_cam(K, world_from_cam, width, height)
        drawn_ee = ee
        if misalign is not None:
            drawn_ee = EndEffector.from_matrix(misalign(camera)[0].numpy(), ee.is_open, ee.gripper_width_m)
        if self.output == "layer":
            target = torch.zeros((height, width, 4) if last else (4, height, width), dtype=torch.float32)
        else:
            target = image if self.inplace else image.clone()
        canvas = (target if last else target.permute(1, 2, 0)).numpy()
        float_canvas = target.dtype == torch.float32
        render_view(
            camera.kind,
            canvas if float_canvas else check_rgb(canvas, name=camera.image),
            depth.numpy(),
            core_camera,
            drawn_ee,
            core_style,
            camera.depth_scale,
            traced=False,
            float_canvas=float_canvas,
        )
        return target

    def _cam_from_world(
        self,
        sample: Mapping[str, Any],
        camera: CameraFeatures,
        leading: tuple[int, ...],
        pose: torch.Tensor,
        device: torch.device,
        dtype: torch.dtype,
    ) -> torch.Tensor:
        """The view's ``cam_from_world`` ``(N, 4, 4)`` (or ``(4, 4)`` from a constant) in ``dtype``: the
        camera's own feature, or ``inverse(world_from_ee @ ee_from_cam)`` of the poses ``pose`` ``(N, 4, 4)``."""
        if camera.cam_from_world is not None:
            return self._matrix(sample, camera.cam_from_world, leading, (4, 4), device, dtype)
        ee_from_cam = self._matrix(sample, camera.ee_from_cam, leading, (4, 4), device, dtype)
        return invert_rigid(pose @ ee_from_cam)

    def _misalignment(self, sample: Mapping[str, Any], leading: tuple[int, ...]) -> Misalignment | None:
        """The style's jitter on the ``N = prod(leading)`` frames (None for a style without one): a function
        of a camera giving the poses ``(N, 4, 4)`` float64 on the CPU misaligned as the core misaligns them
        (:func:`aimbot.render.jittered`): keyed on the float64 pose, with ``frame="camera"`` also on the
        view's float64 ``cam_from_world``, and on the ``jitter_key`` feature when there is one.

        The poses and keys are read once per call; with ``frame="ee"`` every camera sees the same
        misaligned poses, drawn once."""
        jitter = self.style.jitter  # type: ignore[union-attr]
        if jitter is None:
            return None
        cpu = torch.device("cpu")
        pose, _, _, _, extra = self.ee.read(sample, leading, torch.float64, cpu)
        keys = sample_keys(pose[:, :3, :], extra)
        if jitter.frame == "ee":
            moved = jittered(pose, jitter, keys)
            return lambda camera: moved

        def per_camera(camera: CameraFeatures) -> torch.Tensor:
            cam_from_world = self._cam_from_world(sample, camera, leading, pose, cpu, torch.float64)
            return jittered(pose, jitter, keys, cam_from_world)

        return per_camera

    def _matrix(
        self,
        sample: Mapping[str, Any],
        value: FeatureOrMatrix,
        leading: tuple[int, ...],
        shape: tuple[int, int],
        device: torch.device,
        dtype: torch.dtype,
    ) -> torch.Tensor:
        """``(N, *shape)`` from a feature reference, or ``shape`` from a constant (broadcast by the engine)."""
        if isinstance(value, str):
            values = select(sample, value, leading)
            if values.shape[-1] != shape[0] * shape[1]:
                raise fail(value, f"holds {values.shape[-1]} values per frame", f"store {shape[0]}x{shape[1]} values")
            check_finite_rows(values.reshape(-1, values.shape[-1]), value, leading, _FINITE_FIX)
            return values.reshape(-1, *shape).to(device=device, dtype=dtype)
        return torch.tensor(value, dtype=dtype, device=device)


def _core_canvas(image: torch.Tensor) -> bool:
    """Whether the numba core can draw into ``image`` where it lies: one CPU image, uint8 or float32."""
    return (
        image.device.type == "cpu"
        and image.ndim == 3
        and image.dtype in (torch.uint8, torch.float32)
        and not image.requires_grad
    )


def _value(sample: Mapping[str, Any], key: str) -> torch.Tensor:
    if key not in sample:
        raise fail(key, "is no feature of the sample", f"use one of {', '.join(sample)}")
    value = sample[key]
    return value if isinstance(value, torch.Tensor) else torch.as_tensor(np.asarray(value))


def _image(sample: Mapping[str, Any], key: str) -> torch.Tensor:
    image = _value(sample, key)
    if image.ndim < 3:
        raise fail(key, f"has shape {tuple(image.shape)}", "pass (3, H, W) or (H, W, 3) images (batched: leading axes)")
    return image
