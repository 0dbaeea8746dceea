"""Camera calibration files: fixed (shoulder) cameras and wrist cameras that ride on the end-effector.

File format (JSON, or YAML with PyYAML installed), described in full in ``docs/robot.md``::

    {
      "world_from_base": [0, 0, 0, 0, 0, 0],            # optional robot base pose in the world
      "cameras": {
        "left_shoulder": {
          "intrinsics": {"fx": 615.0, "fy": 615.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480},
          "base_from_cam": [0.1, 0.5, 0.6, -2.1, 0.0, -2.6]          # DROID: xyz + extrinsic "xyz" Euler
        },
        "wrist": {
          "intrinsics": {"K": [[...], [...], [...]], "width": 640, "height": 480},
          "ee_from_cam": {"xyz": [0.05, 0.0, -0.05], "quat": [0, 0, 0.38, 0.92], "quat_order": "xyzw"}
        }
      }
    }

A camera has exactly one pose key: ``world_from_cam`` or ``base_from_cam`` (a fixed camera) or
``ee_from_cam`` (a wrist camera, the hand-eye calibration result, whose pose is recomputed per frame as
``world_from_ee @ ee_from_cam``).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.errors import InputError, check_known_keys, fail
from aimbot.geometry import check_rigid, euler_to_matrix, invert_rigid, quat_to_matrix, rigid_transform

FIXED_POSE_KEYS = ("world_from_cam", "base_from_cam")
WRIST_POSE_KEY = "ee_from_cam"


def pose_from_spec(spec: Any, where: str) -> NDArray[np.float64]:
    """A ``(4, 4)`` rigid transform from one of the pose forms a calibration file may hold.

    Forms:
        * a 4x4 nested list (row-major ``[R t; 0 0 0 1]``), or ``{"matrix": <4x4>}``;
        * 6 numbers ``[x, y, z, a, b, c]``: DROID's form, position plus extrinsic ``"xyz"`` Euler angles
          in radians;
        * ``{"xyz": [x, y, z], "quat": [...], "quat_order": "xyzw" | "wxyz"}`` (the order is required);
        * ``{"xyz": [x, y, z], "euler": [a, b, c], "axes": "xyz", "degrees": false}``.

    Convention:
        The transform named by the key (``destination_from_source``) maps source-frame points to the
        destination frame; metres; Euler axes in SciPy's naming (lower-case extrinsic, upper-case
        intrinsic); radians unless ``"degrees": true``. Camera frames use OpenCV axes (x right, y down,
        z forward).

    Args:
        spec: the parsed JSON/YAML value.
        where: the key path, used in error messages (e.g. ``"cameras.left.world_from_cam"``).
    """
    from aimbot.io import json_array, json_boolean, json_string, numbers_array

    try:
        if isinstance(spec, Mapping):
            keys = set(spec)
            rotation_keys = ("quat", "quat_order") if "quat" in keys else ("euler", "axes", "degrees")
            check_known_keys(spec, ("matrix",) if "matrix" in keys else ("xyz", *rotation_keys), where)
            if "matrix" in keys:
                return check_rigid(json_array(spec, "matrix", where), where)
            if "xyz" not in keys:
                raise fail(where, f"has keys {sorted(keys)}",
                           'give "matrix", or "xyz" with "quat" + "quat_order" or with "euler"')  # fmt: skip
            xyz = json_array(spec, "xyz", where, (3,))
            if "quat" in keys:
                if "quat_order" not in keys:
                    raise fail(f"{where}.quat_order", "is missing",
                               'say "xyzw" (ROS, SciPy, robosuite) or "wxyz" (MuJoCo)')  # fmt: skip
                rotation = quat_to_matrix(
                    json_array(spec, "quat", where), json_string(spec, "quat_order", where, "xyzw")
                )
            elif "euler" in keys:
                axes, degrees = json_string(spec, "axes", where, "xyz"), json_boolean(spec, "degrees", where, False)
                rotation = euler_to_matrix(json_array(spec, "euler", where, (3,)), axes, degrees)
            else:
                raise fail(where, "has xyz but no rotation", 'add "quat" + "quat_order" or "euler"')
            return rigid_transform(rotation, xyz)
        array = numbers_array(spec, where, "the pose", (4, 4), (6,))
    except InputError as error:
        if str(error).startswith(where):
            raise
        raise fail(where, str(error), "fix the pose in the calibration file") from None
    except (TypeError, ValueError) as error:
        raise fail(where, f"cannot be read as numbers ({error})", "give a 4x4 matrix or 6 numbers") from None
    if array.shape == (4, 4):
        return check_rigid(array, where)
    if array.shape == (6,):
        return rigid_transform(euler_to_matrix(array[3:], "xyz"), array[:3])
    raise fail(where, f"has shape {array.shape}",
               "give a 4x4 matrix, 6 numbers (xyz + extrinsic xyz Euler, radians) or a dict")  # fmt: skip


def intrinsics_from_spec(spec: Any, where: str) -> tuple[NDArray[np.float64], int, int]:
    """``(K, width, height)`` from ``{"K", "width", "height"}`` or ``{"fx", "fy", "cx", "cy", ...}``.

    ``ppx``/``ppy`` (RealSense's names) are accepted for ``cx``/``cy``.

    Convention:
        Pixels, principal point with pixel centres at integer coordinates (OpenCV's and RealSense's
        ``ppx``/``ppy`` convention). A calibration made with another convention (e.g. pixel corners at
        integers) must shift ``cx, cy`` by 0.5 first.
    """
    if not isinstance(spec, Mapping):
        raise fail(where, f"is {type(spec).__name__}", 'give a dict with "K" or "fx", "fy", "cx", "cy"')
    from aimbot.io import json_array, json_number, json_size

    focal_keys = ("K",) if "K" in spec else ("fx", "fy", "cx", "cy", "ppx", "ppy")
    check_known_keys(spec, ("width", "height", *focal_keys), where)
    for names in (("cx", "ppx"), ("cy", "ppy")):
        if all(name in spec for name in names):
            raise fail(where, f"gives both {names[0]!r} and {names[1]!r}", "keep one (RealSense's name is the second)")
    for key in ("width", "height"):
        if key not in spec:
            raise fail(f"{where}.{key}", "is missing", "give the image size in pixels the intrinsics belong to")
    width, height = json_size(spec, "width", where), json_size(spec, "height", where)
    if "K" in spec:
        return json_array(spec, "K", where, (3, 3)), width, height
    cx_key = "cx" if "cx" in spec else "ppx"
    cy_key = "cy" if "cy" in spec else "ppy"
    missing = [key for key in ("fx", "fy", cx_key, cy_key) if key not in spec]
    if missing:
        raise fail(f"{where}", f"lacks {missing}", 'give "K" or "fx", "fy", "cx", "cy" in pixels')
    fx, fy, cx, cy = (json_number(spec, key, where) for key in ("fx", "fy", cx_key, cy_key))
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return K, width, height


@dataclass(frozen=True, eq=False)
class WristCamera:
    """A camera rigidly mounted on the end-effector (hand-eye calibrated).

    Convention:
        ``ee_from_cam`` maps camera-frame points (OpenCV axes) to the end-effector frame, metres; it is
        relative to the same end-effector frame as the poses it is combined with (e.g. the output of
        :func:`aimbot.robot.panda_forward_kinematics` with the same ``hand``).

    Attributes:
        K: ``(3, 3)`` intrinsics in pixels.
        ee_from_cam: ``(4, 4)`` rigid transform.
        width, height: image size in pixels.
    """

    K: NDArray[np.float64]
    ee_from_cam: NDArray[np.float64]
    width: int
    height: int

    def camera(self, world_from_ee: ArrayLike) -> Camera:
        """The camera at end-effector pose ``world_from_ee`` ``(4, 4)`` or ``(F, 4, 4)`` (one per frame).

        Convention:
            ``world_from_cam = world_from_ee @ ee_from_cam``; metres; OpenCV camera axes.
        """
        pose = check_rigid(world_from_ee, "world_from_ee")
        return Camera(self.K, invert_rigid(pose @ self.ee_from_cam), self.width, self.height)


@dataclass(frozen=True, eq=False)
class Calibration:
    """The cameras of a robot cell: fixed cameras with a pose in the world, wrist cameras on the EE.

    Attributes:
        fixed: name -> :class:`aimbot.Camera` (pose fixed in the world).
        wrist: name -> :class:`WristCamera` (pose follows the end-effector).
        world_from_base: ``(4, 4)`` pose of the robot base in the world (identity when the world is the
            robot base frame).
    """

    fixed: Mapping[str, Camera]
    wrist: Mapping[str, WristCamera]
    world_from_base: NDArray[np.float64] = field(default_factory=lambda: np.eye(4))

    @property
    def names(self) -> tuple[str, ...]:
        """All camera names, fixed first, in file order."""
        return tuple(self.fixed) + tuple(self.wrist)

    def kind(self, name: str) -> Literal["fixed", "wrist"]:
        """``"fixed"`` or ``"wrist"`` (the ``kind`` of :class:`aimbot.View`)."""
        self._check(name)
        return "fixed" if name in self.fixed else "wrist"

    def camera(self, name: str, world_from_ee: ArrayLike | None = None) -> Camera:
        """The :class:`aimbot.Camera` named ``name``; a wrist camera needs ``world_from_ee`` ``(4, 4)``.

        Convention:
            Wrist: ``world_from_cam = world_from_ee @ ee_from_cam`` (metres, OpenCV axes).
        """
        self._check(name)
        if name in self.fixed:
            return self.fixed[name]
        if world_from_ee is None:
            raise fail("world_from_ee", f"is needed for wrist camera {name!r}",
                       "pass the end-effector pose (4x4) of this frame")  # fmt: skip
        return self.wrist[name].camera(world_from_ee)

    def cameras(self, world_from_ee: ArrayLike | None = None) -> dict[str, Camera]:
        """Every camera at this frame: fixed ones as they are, wrist ones at ``world_from_ee``."""
        return {name: self.camera(name, world_from_ee) for name in self.names}

    def _check(self, name: str) -> None:
        if name not in self.fixed and name not in self.wrist:
            raise fail("camera", f"{name!r} is not in the calibration", f"use one of {list(self.names)}")


def calibration_from_dict(data: Mapping[str, Any], source: str = "calibration") -> Calibration:
    """Build a :class:`Calibration` from parsed JSON/YAML (see the module docstring and docs/robot.md).

    Convention:
        ``world_from_cam`` poses are in the world; ``base_from_cam`` poses (DROID's) are in the robot
        base frame and become ``world_from_base @ base_from_cam``; ``ee_from_cam`` marks a wrist camera.
        Metres, radians, OpenCV camera axes.

    Args:
        data: the parsed file.
        source: the file name, used in error messages.
    """
    if not isinstance(data, Mapping) or "cameras" not in data or not isinstance(data["cameras"], Mapping):
        raise fail(source, 'has no "cameras" mapping', 'give {"cameras": {"<name>": {...}}} (see docs/robot.md)')
    check_known_keys(data, ("cameras", "world_from_base"), f"{source}:")
    world_from_base = (
        pose_from_spec(data["world_from_base"], f"{source}: world_from_base")
        if "world_from_base" in data
        else np.eye(4)
    )
    fixed: dict[str, Camera] = {}
    wrist: dict[str, WristCamera] = {}
    for name, spec in data["cameras"].items():
        where = f"{source}: cameras.{name}"
        if not isinstance(spec, Mapping) or "intrinsics" not in spec:
            raise fail(where, 'has no "intrinsics"', 'give "intrinsics": {"fx", "fy", "cx", "cy", "width", "height"}')
        check_known_keys(spec, ("intrinsics", *FIXED_POSE_KEYS, WRIST_POSE_KEY), where)
        K, width, height = intrinsics_from_spec(spec["intrinsics"], f"{where}.intrinsics")
        pose_keys = [key for key in (*FIXED_POSE_KEYS, WRIST_POSE_KEY) if key in spec]
        if len(pose_keys) != 1:
            raise fail(
                where,
                f"has pose keys {pose_keys}",
                'give exactly one of "world_from_cam", "base_from_cam" (fixed) or "ee_from_cam" (wrist)',
            )
        key = pose_keys[0]
        pose = pose_from_spec(spec[key], f"{where}.{key}")
        try:
            if key == WRIST_POSE_KEY:
                Camera(K, np.eye(4), width, height)  # validates the intrinsics
                wrist[str(name)] = WristCamera(K, pose, width, height)
            else:
                world_from_cam = pose if key == "world_from_cam" else world_from_base @ pose
                fixed[str(name)] = Camera.from_world_from_cam(K, world_from_cam, width, height)
        except InputError as error:
            raise fail(where, str(error), "fix this camera's entry") from None
    return Calibration(fixed=fixed, wrist=wrist, world_from_base=world_from_base)


def read_calibration_file(path: str | Path, argument: str = "calibration") -> Any:
    """The parsed document of a calibration file: ``.json``, or ``.yaml``/``.yml`` (needs PyYAML, extra
    ``robot``). What :func:`load_calibration` and a spec's ``file:`` references read (one reader).

    Raises:
        InputError: naming ``argument``: the file is missing, unreadable, or not valid JSON/YAML.
    """
    from aimbot.io import read_text

    path = Path(path)
    text = read_text(path, argument, "a .json or .yaml calibration file (see docs/robot.md)")
    if path.suffix.lower() in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError:
            raise fail(argument, f"{path.name} is YAML but PyYAML is not installed",
                       "pip install 'aimbot[robot]' (or pyyaml), or use JSON") from None  # fmt: skip
        try:
            return yaml.safe_load(text)
        except yaml.YAMLError as error:
            problem = " ".join(str(error).split())
            raise fail(argument, f"{path.name} is not valid YAML ({problem})", "fix the file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise fail(argument, f"{path.name} is not valid JSON ({error})", "fix the file") from None


def load_calibration(path: str | Path) -> Calibration:
    """Read a calibration file: ``.json``, or ``.yaml``/``.yml`` (needs PyYAML, extra ``robot``).

    The format is described in ``docs/robot.md`` and in :func:`calibration_from_dict`.
    """
    return calibration_from_dict(read_calibration_file(path), source=Path(path).name)
