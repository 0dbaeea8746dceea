"""The declarative dataset spec: which keys of a dataset hold what AimBot needs.

A spec is a small TOML file::

    [cameras.agentview]
    rgb = "obs/agentview_image"          # (T, H, W, 3) uint8 column
    depth = "obs/agentview_depth"        # (T, H, W) or (T, H, W, 1) column, or "plane:z=0.8" for a camera
                                         # without depth: a plane's depth (docs/depth-free.md)
    depth_unit = "m"                     # "m", "mm", "cm", "um", with a count: "100um" / "0.1mm"
                                         # (D405), or depth_scale = <metres per unit> (e.g. 0.0001)
    kind = "fixed"                       # "fixed" (shooting line) or "wrist" (reticle)
    orientation = "flip_vertical"        # how the stored image differs from upright:
                                         # "none", "flip_vertical", "flip_horizontal", "rotate_180"
    K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]            # inline, or a reference (below)
    cam_from_world = "obs/agentview_cam_from_world"      # or world_from_cam = ...

    [cameras.eye_in_hand]
    rgb = "obs/robot0_eye_in_hand_image"
    depth = "obs/robot0_eye_in_hand_depth"
    kind = "wrist"
    K = "attr:robot0_eye_in_hand_K"
    ee_from_cam = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]  # world_from_ee @ ee_from_cam

    [end_effector]
    position = "obs/robot0_eef_pos"      # (T, 3), or a slice such as "state[0:3]"
    rotation = "obs/robot0_eef_quat"
    rotation_convention = "quat_xyzw"    # quat_xyzw | quat_wxyz | axis_angle | matrix |
                                         # euler_<axes> (SciPy axes, e.g. euler_xyz, euler_XYZ)
    degrees = false                      # Euler angles in degrees
    # or: pose = "obs/ee_pose"           # (T, 4, 4) world_from_ee
    # or, for joint angles only: forward kinematics (aimbot.robot.kinematics.kinematic_model)
    # joints = "observation.state[0:7]"  # (T, J) radians, in the model's joint order
    # robot = "panda"                    # "panda" (flange) | "robosuite:UR5e" (robosuite's end effector) |
    #                                    # "urdf:arm.urdf" with link = "tool0" (that URDF link)
    # link_from_ee = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1034], [0, 0, 0, 1]]  # required: the tool
    #                                    # centre in the end link (here 10.34 cm along its z axis)
    # world_from_base = [[...]]          # optional (identity): the robot base in the world

    [gripper]
    key = "obs/robot0_gripper_qpos"      # value(s) deciding open/closed, e.g. "actions[6]"
    reduce = "difference"                # first | mean | sum | difference (v[0] - v[1]) | min_abs
                                         # (min |v|: official LIBERO, open when both |q| > 0.035)
    open_when = "above"                  # "above" or "below" the threshold means open
    threshold = 0.02
    width = "obs/robot0_gripper_qpos"    # optional finger opening (metres after width_scale and
    width_reduce = "difference"          # width_reduce; robosuite Panda: q[0] - q[1])

    [actions]                            # optional: what a chunk cue previews (docs/cues.md)
    key = "actions"                      # (T, D) column, D >= 3; columns 0-2: the position part
    kind = "delta"                       # "delta": EE displacement per step, base frame, scale_m per unit;
    scale_m = 0.05                       # "absolute": EE position in the base frame, metres
    horizon = 10                         # frame t previews actions t .. t + horizon - 1
    world_from_base = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]  # optional (identity)

References (``K``, ``cam_from_world``, ``world_from_cam``, ``ee_from_cam``, ``position`` ...):

- an inline TOML array (a static value);
- ``"<column>"`` or ``"<column>[a:b]"`` / ``"<column>[i]"``: a per-frame column of the episode
  (the slice applies to the per-frame axis); a column whose frame values are all equal is a static
  value in effect;
- ``"attr:<name>"``: an episode attribute, else a dataset-level metadata entry (HDF5 attributes);
- ``"file:<path>#<dotted.key>"``: a value inside a JSON or YAML file (``path`` relative to the
  spec file), or ``"file:<path>.npz#<name>"`` / ``"file:<path>.npy"``; resolved when loading. Into the
  project's calibration file (``file:cell.json#cameras.<name>.intrinsics`` for ``K``, ``.world_from_cam``
  / ``.base_from_cam`` for ``world_from_cam``, ``.ee_from_cam``, ``#world_from_base``) it means what
  ``aimbot check-calibration`` reads there, every form (see :func:`_file_value`).

Every table and key is checked: an unknown one (``kindd``) is an error naming the closest known name, and
a value still holding a template's ``"TODO: ..."`` (:mod:`aimbot.datasets.template`) is refused.

Convention:
    ``K`` and the camera pose describe the *upright* image, i.e. the stored image after undoing
    ``orientation``; :func:`episode_inputs` returns upright images and :func:`reorient` (its own
    inverse) puts augmented images back into the stored orientation. Poses are 4x4 rigid
    transforms named destination_from_source in metres; camera axes are OpenCV's (x right,
    y down, z forward).
"""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tomllib

from aimbot.datasets.episode import DatasetError, Episode, FeatureInfo, dataset_error
from aimbot.errors import check_known_keys

Orientation = Literal["none", "flip_vertical", "flip_horizontal", "rotate_180"]
ORIENTATIONS = ("none", "flip_vertical", "flip_horizontal", "rotate_180")
ROTATIONS = ("quat_xyzw", "quat_wxyz", "axis_angle", "matrix")
REDUCTIONS = ("first", "mean", "sum", "difference", "min_abs")
CAMERA_POSE_KEYS = ("cam_from_world", "world_from_cam", "ee_from_cam")
#: The tables and keys a spec may hold; anything else is rejected with the closest known name.
SPEC_TABLES = ("cameras", "end_effector", "gripper", "actions")
CAMERA_KEYS = ("rgb", "depth", "depth_unit", "depth_scale", "kind", "orientation", "K", *CAMERA_POSE_KEYS)
#: The ``[end_effector]`` keys of the joint form (:class:`JointsSpec`).
JOINT_KEYS = ("joints", "robot", "link", "link_from_ee", "world_from_base")
END_EFFECTOR_KEYS = ("position", "rotation", "rotation_convention", "degrees", "pose", *JOINT_KEYS)
GRIPPER_KEYS = ("key", "threshold", "open_when", "reduce", "width", "width_scale", "width_reduce")
ACTIONS_KEYS = ("key", "kind", "scale_m", "horizon", "world_from_base")
_REF = re.compile(r"^(?P<key>[^\[\]]+?)(?:\[(?P<a>-?\d*)(?::(?P<b>-?\d*))?\])?$")

#: A reference: a column name (optionally sliced), ``attr:<name>``, or an inline array.
Ref = str | np.ndarray


class SpecError(DatasetError):
    """A spec is malformed or does not match the dataset; the message names the spec entry."""


@dataclass(frozen=True, eq=False)
class CameraSpec:
    """Where one camera's inputs live. See the module docstring for the fields' meaning."""

    name: str
    rgb: str
    depth: str
    K: Ref
    kind: Literal["fixed", "wrist"] = "fixed"
    depth_scale: float | None = None
    orientation: Orientation = "none"
    cam_from_world: Ref | None = None
    world_from_cam: Ref | None = None
    ee_from_cam: Ref | None = None
    #: ``(width, height)`` of the images ``K`` was calibrated for, when its file says (a calibration
    #: file's ``intrinsics``); :func:`check_spec` compares it with the RGB column's.
    calibrated_size: tuple[int, int] | None = None


@dataclass(frozen=True, eq=False)
class EndEffectorSpec:
    """End-effector pose: ``pose`` (4x4 world_from_ee), ``position`` + ``rotation``, or ``joints`` through the
    forward kinematics of ``robot`` (:class:`JointsSpec`)."""

    position: Ref | None = None
    rotation: Ref | None = None
    rotation_convention: str = ""
    degrees: bool = False
    pose: Ref | None = None
    joints: JointsSpec | None = None


@dataclass(frozen=True, eq=False)
class JointsSpec:
    """The end-effector pose from joint angles: ``world_from_base @ base_from_link(joints) @ link_from_ee``.

    Attributes:
        key: the ``(T, J)`` joint column (radians; metres for prismatic joints), optionally sliced, in the model's
            joint order.
        robot: the kinematic model (:func:`aimbot.robot.kinematics.kinematic_model`): ``"panda"``,
            ``"robosuite:<Robot>"`` or ``"urdf:<path>"`` (made absolute against the spec's folder).
        link_from_ee: the tool-centre offset, ``(4, 4)``, required: the end-effector frame (+z where the gripper
            points) in the model's end-link frame.
        link: the URDF link the model ends at (URDF robots only).
        world_from_base: static ``(4, 4)`` robot base in the world; None: the world is the base frame.
    """

    key: Ref
    robot: str
    link_from_ee: Ref
    link: str | None = None
    world_from_base: Ref | None = None


@dataclass(frozen=True, eq=False)
class GripperSpec:
    """Open rule: ``reduce(values(key)) > threshold`` is open when ``open_when == "above"``."""

    key: Ref
    threshold: float = 0.0
    open_when: Literal["above", "below"] = "above"
    reduce: str = "first"
    width: Ref | None = None
    width_scale: float = 1.0
    width_reduce: str = "first"


@dataclass(frozen=True, eq=False)
class ActionsSpec:
    """How the recorded actions move the end-effector (what :class:`aimbot.ChunkCue` previews).

    Attributes:
        key: the ``(T, D)`` action column (``D >= 3``, columns 0-2 the position part), optionally sliced.
        kind: ``"delta"`` (displacement per step in the base frame, ``scale_m`` metres per unit) or
            ``"absolute"`` (end-effector position in the base frame, metres).
        scale_m: metres per unit of a delta action (robosuite/LIBERO OSC: 0.05).
        horizon: frame ``t`` previews actions ``t .. t + horizon - 1`` (fewer at the episode's end).
        world_from_base: static ``(4, 4)`` pose of the robot base in the world; None: identity.
    """

    key: Ref
    kind: Literal["delta", "absolute"]
    scale_m: float = 1.0
    horizon: int = 10
    world_from_base: Ref | None = None


@dataclass(frozen=True, eq=False)
class Spec:
    """A whole spec: cameras by name, the end effector, the gripper and (optionally) the actions.

    ``source`` names it in messages (the path as given); ``path`` is the absolute path of the file it
    was read from (None for a spec built from a document), what an output records, so that the same job
    run from another folder writes the same metadata.
    """

    cameras: dict[str, CameraSpec]
    end_effector: EndEffectorSpec
    gripper: GripperSpec
    source: str = "<spec>"
    actions: ActionsSpec | None = None
    path: Path | None = None


# ----------------------------------------------------------------------------------------------
# loading


def _static(value: Any, where: str, base: Path | None) -> Ref:
    """An inline TOML array -> float array; strings stay references (``file:`` resolved)."""
    if isinstance(value, str):
        if value.startswith("file:"):
            return _file_value(value, where, base)[0]
        if not (value.startswith("attr:") or _REF.match(value)):
            raise SpecError(f"{where}: {value!r} is not a column reference like 'key' or 'key[0:3]'")
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SpecError(f"{where}: {value!r} is neither a key nor a numeric array") from e
    return arr


#: Spec entries that hold a rigid transform: a ``file:`` reference to one reads every pose form of a
#: calibration file (:func:`aimbot.robot.calibration.pose_from_spec`).
POSE_ENTRIES = (*CAMERA_POSE_KEYS, "pose", "world_from_base", "link_from_ee")
#: What a camera entry of a calibration file holds -> the spec entry that may reference it.
CALIBRATION_ITEMS = {"intrinsics": "K", "world_from_cam": "world_from_cam", "base_from_cam": "world_from_cam",
                     "ee_from_cam": "ee_from_cam"}  # fmt: skip


def _file_value(ref: str, where: str, base: Path | None) -> tuple[np.ndarray, tuple[int, int] | None]:
    """The value of a ``file:<path>#<dotted.key>`` reference for the spec entry ``where`` names last
    (``"spec.toml: cameras.front.K"`` -> ``K``), and the ``(width, height)`` its intrinsics belong to
    (None unless it is intrinsics with a size).

    ``.npy`` / ``.npz`` files hold arrays. JSON or YAML files are read as :func:`aimbot.robot.load_calibration`
    reads them; a key ``cameras.<name>.<item>`` into a calibration file (one with ``"cameras"``) is
    parsed by :func:`aimbot.robot.calibration_from_dict` as a whole, so every form it accepts means the
    same here: ``intrinsics`` (``K`` or ``fx``/``fy``/``cx``/``cy``/``ppx``/``ppy``) for ``K``,
    ``world_from_cam`` or ``base_from_cam`` (then ``world_from_base @ base_from_cam``, as the file
    means it) for ``world_from_cam``, ``ee_from_cam`` for ``ee_from_cam``; its ``world_from_base`` for
    ``world_from_base``. Any other key: intrinsics for ``K``, a pose form for the pose entries
    (:data:`POSE_ENTRIES`), else an array of numbers.

    Raises:
        SpecError: naming ``where``: a missing file or key, a file that does not parse, a calibration
            item the entry cannot take, or a value of the wrong form.
    """
    from aimbot.errors import InputError
    from aimbot.robot.calibration import intrinsics_from_spec, pose_from_spec, read_calibration_file

    entry = where.rsplit(".", 1)[-1]
    path_part, _, key = ref[len("file:") :].partition("#")
    path = Path(path_part)
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.is_file():
        raise SpecError(f"{where}: calibration file {path} not found")
    if path.suffix == ".npy":
        return np.asarray(np.load(path), dtype=np.float64), None
    if path.suffix == ".npz":
        with np.load(path) as data:
            if key not in data:
                raise SpecError(f"{where}: {path} has no array {key!r} (has {sorted(data.files)})")
            return np.asarray(data[key], dtype=np.float64), None
    label = f"{where} ({path.name}#{key})"
    parts = [part for part in key.split(".") if part]
    try:
        document = read_calibration_file(path, argument=where)
        if isinstance(document, Mapping) and "cameras" in document and parts[:1] in (["cameras"], ["world_from_base"]):
            return _calibration_value(document, parts, entry, where, path)
        node: Any = document
        for part in parts:
            if not isinstance(node, Mapping) or part not in node:
                raise SpecError(f"{where}: {path} has no entry {key!r} (stopped at {part!r})")
            node = node[part]
        if entry == "K" and isinstance(node, Mapping):
            K, width, height = intrinsics_from_spec(node, label)
            return K, (width, height)
        if entry in POSE_ENTRIES and (isinstance(node, Mapping) or np.size(node) == 6):
            return pose_from_spec(node, label), None
        from aimbot.io import numbers_array

        value = numbers_array(node, label, "the value", np.shape(node)) if isinstance(node, list) else node
        return np.asarray(value, dtype=np.float64), None
    except InputError as error:
        raise SpecError(str(error)) from None
    except (TypeError, ValueError) as error:
        raise SpecError(f"{label}: is not an array of numbers ({error}); point at a numeric entry") from None


def _calibration_value(
    document: Mapping[str, Any], parts: list[str], entry: str, where: str, path: Path
) -> tuple[np.ndarray, tuple[int, int] | None]:
    """:func:`_file_value` of a key into a calibration file's parsed ``document``."""
    from aimbot.robot.calibration import calibration_from_dict

    calibration = calibration_from_dict(document, source=path.name)  # the whole file, as check-calibration reads it
    if parts == ["world_from_base"] and entry == "world_from_base":
        return calibration.world_from_base, None
    if len(parts) != 3 or parts[0] != "cameras":
        raise SpecError(f"{where}: {path.name}#{'.'.join(parts)} is not an entry {entry} can take; point at "
                        "cameras.<name>.intrinsics (K), .world_from_cam or .base_from_cam (world_from_cam), "
                        ".ee_from_cam (ee_from_cam), or world_from_base (world_from_base)")  # fmt: skip
    name, item = parts[1], parts[2]
    check_known_keys({name: None}, calibration.names, f"{where}: {path.name} cameras", SpecError)
    if item not in document["cameras"][name]:
        raise SpecError(f"{where}: {path.name}'s camera {name!r} has no {item!r} (it has "
                        f"{', '.join(document['cameras'][name])}); point at one of those")  # fmt: skip
    wanted = CALIBRATION_ITEMS.get(item)
    if wanted != entry:
        fix = f'write {wanted} = "file:{path.name}#cameras.{name}.{item}"' if wanted else "point at another item"
        raise SpecError(f"{where}: {path.name}'s cameras.{name}.{item} is not a value for {entry}; {fix}")
    if item == "intrinsics":
        camera = calibration.fixed[name] if name in calibration.fixed else calibration.wrist[name]
        return np.asarray(camera.K, dtype=np.float64), (camera.width, camera.height)
    if item == "ee_from_cam":
        return calibration.wrist[name].ee_from_cam, None
    return calibration.fixed[name].world_from_cam, None  # base_from_cam: world_from_base @ base_from_cam


def _choice(value: Any, options: tuple[str, ...], where: str) -> str:
    if value not in options:
        raise SpecError(f"{where}: {value!r} is not one of {', '.join(options)}")
    return str(value)


def _table(value: Any, known: tuple[str, ...], where: str) -> Mapping[str, Any]:
    """``value`` checked to be a table whose keys are all ``known`` (:func:`aimbot.errors.check_known_keys`)."""
    if not isinstance(value, Mapping):
        table = where.split(": ")[-1]
        raise SpecError(f"{where}: is {type(value).__name__} {value!r}, not a table; write it as [{table}]")
    check_known_keys(value, known, where, SpecError)
    return value


#: Metres per unit of the depth units a spec's ``depth_unit`` may name (with an optional count before it).
DEPTH_UNITS_M = {"m": 1.0, "cm": 0.01, "mm": 0.001, "um": 1e-6, "µm": 1e-6}
_DEPTH_UNIT = re.compile(r"^(?P<count>\d+(?:\.\d*)?|\.\d+)?\s*(?P<unit>m|cm|mm|um|µm)$")


def depth_scale_of_unit(unit: str) -> float | None:
    """Metres per stored depth unit of a ``depth_unit``: ``"m"`` (None: already metres), ``"mm"`` (0.001),
    ``"cm"``, ``"um"``/``"µm"``, each optionally after a count: ``"100um"`` or ``"0.1mm"`` is 0.0001
    (a RealSense D405's unit), ``"0.25mm"`` 0.00025. None also for a unit of exactly one metre.

    Raises:
        ValueError: ``unit`` is not of that form.
    """
    found = _DEPTH_UNIT.match(unit.strip()) if isinstance(unit, str) else None
    if found is None:
        raise ValueError(f"{unit!r} is not a depth unit like 'm', 'mm', '100um' or '0.1mm'")
    scale = float(found["count"] or 1.0) * DEPTH_UNITS_M[found["unit"]]
    return None if scale == 1.0 else scale


def _depth_scale(entry: Mapping[str, Any], where: str) -> float | None:
    """Metres per stored depth unit of a camera entry (``depth_scale``, or ``depth_unit``, default metres)."""
    if "depth_scale" in entry:
        scale = entry["depth_scale"]
        if isinstance(scale, bool) or not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0:
            raise SpecError(f"{where}.depth_scale: {scale!r} is not metres per unit > 0 (RealSense D435: 0.001, D405: "
                            "0.0001)")  # fmt: skip
        return float(scale)
    try:
        return depth_scale_of_unit(entry.get("depth_unit", "m"))
    except ValueError as error:
        raise SpecError(f"{where}.depth_unit: {error}; or give depth_scale (metres per unit)") from None


def _reject_unfilled(value: Any, source: str, path: str) -> None:
    """Raise naming the first value still holding a template's ``"TODO: ..."`` (:mod:`aimbot.datasets.template`)."""
    if isinstance(value, Mapping):
        for key, item in value.items():
            _reject_unfilled(item, source, f"{path}.{key}" if path else str(key))
    elif isinstance(value, str) and value.startswith("TODO"):
        raise SpecError(f"{source}: {path}: is still the template's {value!r}; fill it in (the template cannot "
                        "know it, and no default is assumed)")  # fmt: skip


def parse_spec(data: Mapping[str, Any], *, source: str = "<spec>", base: Path | None = None) -> Spec:
    """Build a :class:`Spec` from a parsed TOML document (see the module docstring).

    Every table and key is checked against the ones the spec knows (:data:`SPEC_TABLES`,
    :data:`CAMERA_KEYS`, ...): an unknown one is an error suggesting the closest known name, never
    ignored.

    Raises:
        SpecError: naming ``source`` and the key path of the first problem.
    """
    check_known_keys(data, SPEC_TABLES, f"{source}:", SpecError)
    _reject_unfilled(data, source, "")
    cams: dict[str, CameraSpec] = {}
    raw_cams = data.get("cameras")
    if not isinstance(raw_cams, Mapping) or not raw_cams:
        raise SpecError(f"{source}: [cameras.<name>] tables are missing; declare at least one camera")
    for name, raw in raw_cams.items():
        w = f"{source}: cameras.{name}"
        entry = _table(raw, CAMERA_KEYS, w)
        for req in ("rgb", "depth", "K"):
            if req not in entry:
                raise SpecError(f"{w}.{req} is missing")
        kind = _choice(entry.get("kind", "fixed"), ("fixed", "wrist"), f"{w}.kind")
        poses = [k for k in CAMERA_POSE_KEYS if k in entry]
        if len(poses) != 1:
            raise SpecError(
                f"{w}: give exactly one of cam_from_world, world_from_cam, ee_from_cam (got {poses or 'none'})"
            )
        if "depth_unit" in entry and "depth_scale" in entry:
            raise SpecError(f"{w}: gives both depth_unit and depth_scale; keep one")
        if depth_plane(str(entry["depth"]), f"{w}.depth") is not None and "depth_scale" in entry:
            raise SpecError(f"{w}.depth_scale: a plane's depth is in metres; remove depth_scale")
        K_ref = entry["K"]
        K, calibrated_size = (
            _file_value(K_ref, f"{w}.K", base)
            if isinstance(K_ref, str) and K_ref.startswith("file:")
            else (_static(K_ref, f"{w}.K", base), None)
        )
        cams[name] = CameraSpec(
            name=name,
            rgb=str(entry["rgb"]),
            depth=str(entry["depth"]),
            K=K,
            calibrated_size=calibrated_size,
            kind=kind,  # type: ignore[arg-type]
            depth_scale=_depth_scale(entry, w),
            orientation=_choice(entry.get("orientation", "none"), ORIENTATIONS, f"{w}.orientation"),  # type: ignore[arg-type]
            **{p: _static(entry[p], f"{w}.{p}", base) for p in poses},
        )
    w = f"{source}: end_effector"
    if "end_effector" not in data:
        raise SpecError(f"{source}: [end_effector] table is missing")
    ee = _table(data["end_effector"], END_EFFECTOR_KEYS, w)
    if "joints" in ee:
        ee_spec = EndEffectorSpec(joints=_parse_joints(ee, w, base))
    elif "pose" in ee:
        alongside = [key for key in ee if key != "pose"]
        if alongside:
            raise SpecError(f"{w}: gives pose and {', '.join(alongside)}; pose is the whole (4, 4) world_from_ee, "
                            "remove the others (or remove pose)")  # fmt: skip
        ee_spec = EndEffectorSpec(pose=_static(ee["pose"], f"{w}.pose", base))
    else:
        for req in ("position", "rotation"):
            if req not in ee:
                raise SpecError(f"{w}.{req} is missing (or give pose = a (T, 4, 4) world_from_ee column)")
        if "rotation_convention" not in ee:
            raise SpecError(f"{w}.rotation_convention is missing; say how rotation is stored: quat_xyzw (ROS, SciPy, "
                            "robosuite), quat_wxyz (MuJoCo), axis_angle, matrix or euler_<axes>")  # fmt: skip
        conv = str(ee["rotation_convention"])
        if conv not in ROTATIONS and not re.fullmatch(r"euler_([xyz]{3}|[XYZ]{3})", conv):
            raise SpecError(f"{w}.rotation_convention: {conv!r} is not one of {', '.join(ROTATIONS)} or euler_<axes>")
        ee_spec = EndEffectorSpec(
            position=_static(ee["position"], f"{w}.position", base),
            rotation=_static(ee["rotation"], f"{w}.rotation", base),
            rotation_convention=conv,
            degrees=bool(ee.get("degrees", False)),
        )
    w = f"{source}: gripper"
    if "gripper" not in data:
        raise SpecError(f"{source}: [gripper] table with key = ... is missing")
    g = _table(data["gripper"], GRIPPER_KEYS, w)
    if "key" not in g:
        raise SpecError(f'{w}.key is missing; name the value(s) deciding open/closed, e.g. key = "actions[-1]"')
    grip = GripperSpec(
        key=_static(g["key"], f"{w}.key", base),
        threshold=float(g.get("threshold", 0.0)),
        open_when=_choice(g.get("open_when", "above"), ("above", "below"), f"{w}.open_when"),  # type: ignore[arg-type]
        reduce=_choice(g.get("reduce", "first"), REDUCTIONS, f"{w}.reduce"),
        width=_static(g["width"], f"{w}.width", base) if "width" in g else None,
        width_scale=float(g.get("width_scale", 1.0)),
        width_reduce=_choice(g.get("width_reduce", "first"), REDUCTIONS, f"{w}.width_reduce"),
    )
    actions = _parse_actions(data.get("actions"), source, base)
    return Spec(cameras=cams, end_effector=ee_spec, gripper=grip, source=source, actions=actions)


def _parse_joints(ee: Mapping[str, Any], w: str, base: Path | None) -> JointsSpec:
    """The joint form of ``[end_effector]``: ``joints`` + ``robot`` + ``link_from_ee`` (+ ``link``,
    ``world_from_base``)."""
    others = sorted(set(ee) - set(JOINT_KEYS))
    if others:
        raise SpecError(f"{w}: gives joints and {', '.join(others)}; the pose comes from the joints by forward "
                        "kinematics, remove the others (or remove joints)")  # fmt: skip
    if "robot" not in ee:
        raise SpecError(f'{w}.robot is missing; name the kinematic model of the joints: "panda", '
                        '"robosuite:<Robot>" (e.g. "robosuite:UR5e") or "urdf:<path.urdf>"')  # fmt: skip
    if "link_from_ee" not in ee:
        raise SpecError(f"{w}.link_from_ee is missing; state the tool-centre offset, the end-effector frame in the "
                        "model's end link as a 4x4 transform (the identity when the end link is the tool "
                        "centre)")  # fmt: skip
    robot = ee["robot"]
    if not isinstance(robot, str):
        raise SpecError(f'{w}.robot: {robot!r} is not a model name such as "panda"')
    if robot.startswith("urdf:") and base is not None and not Path(robot[5:]).is_absolute():
        robot = f"urdf:{(base / robot[5:]).absolute()}"
    link = ee.get("link")
    if link is not None and not isinstance(link, str):
        raise SpecError(f"{w}.link: {link!r} is not a URDF link name")
    pose = ee.get("world_from_base")
    return JointsSpec(
        key=_static(ee["joints"], f"{w}.joints", base),
        robot=robot,
        link_from_ee=_static(ee["link_from_ee"], f"{w}.link_from_ee", base),
        link=link,
        world_from_base=None if pose is None else _static(pose, f"{w}.world_from_base", base),
    )


def _parse_actions(entry: Any, source: str, base: Path | None) -> ActionsSpec | None:
    """The ``[actions]`` table, or None when the spec has none."""
    if entry is None:
        return None
    w = f"{source}: actions"
    entry = _table(entry, ACTIONS_KEYS, w)
    if "key" not in entry:
        raise SpecError(f'{w}: the [actions] table needs key = the action column (e.g. "actions")')
    if "kind" not in entry:
        raise SpecError(f'{w}.kind is missing; say "delta" (displacement per step) or "absolute" (EE position)')
    kind = _choice(entry["kind"], ("delta", "absolute"), f"{w}.kind")
    if kind == "delta" and "scale_m" not in entry:
        raise SpecError(
            f"{w}.scale_m is missing; give the metres per unit of a delta action (LIBERO/robosuite OSC: 0.05)"
        )
    scale = entry.get("scale_m", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, int | float) or not np.isfinite(scale) or scale <= 0:
        raise SpecError(f"{w}.scale_m: {scale!r} is not metres per unit > 0")
    horizon = entry.get("horizon", 10)
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise SpecError(f"{w}.horizon: {horizon!r} is not a number of actions >= 1")
    pose = entry.get("world_from_base")
    return ActionsSpec(
        key=_static(entry["key"], f"{w}.key", base),
        kind=kind,  # type: ignore[arg-type]
        scale_m=float(scale),
        horizon=horizon,
        world_from_base=None if pose is None else _static(pose, f"{w}.world_from_base", base),
    )


def spec_document(
    spec: Spec, metadata: Mapping[str, Any] | None = None, *, rgb_keys: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """The spec as a JSON-able document that :func:`parse_spec` reads back unchanged in meaning.

    What a written dataset stores (``aimbot["drawable"]["spec"]`` in LeRobot's ``meta/info.json``, the
    ``aimbot`` attribute for HDF5) so that the cues can be drawn later from its own columns: per
    camera the RGB, depth, ``K`` and pose columns, ``kind``, ``orientation`` (the image layout) and
    depth scale; the end-effector and gripper columns. Inline and ``file:`` values become inline
    arrays; ``attr:`` references found in ``metadata`` (the source's attributes, which the output may
    not carry) become inline arrays too; column references stay. ``rgb_keys`` maps a camera's RGB
    column to another (the unaugmented ``<key>_raw`` copy of an augmented dataset).
    """

    def ref(value: Ref | None) -> Any:
        if isinstance(value, np.ndarray):
            return value.tolist()
        if isinstance(value, str) and value.startswith("attr:") and metadata is not None and value[5:] in metadata:
            return np.asarray(metadata[value[5:]], dtype=np.float64).tolist()
        return value

    cameras: dict[str, Any] = {}
    for name, cam in spec.cameras.items():
        entry: dict[str, Any] = {
            "rgb": (rgb_keys or {}).get(cam.rgb, cam.rgb),
            "depth": cam.depth,
            "K": ref(cam.K),
            "kind": cam.kind,
            "orientation": cam.orientation,
        }
        if cam.depth_scale is not None:
            entry["depth_scale"] = cam.depth_scale
        for pose in ("cam_from_world", "world_from_cam", "ee_from_cam"):
            if getattr(cam, pose) is not None:
                entry[pose] = ref(getattr(cam, pose))
        cameras[name] = entry
    ee = spec.end_effector
    if ee.joints is not None:
        j = ee.joints
        end_effector: dict[str, Any] = {"joints": ref(j.key), "robot": j.robot, "link_from_ee": ref(j.link_from_ee)}
        if j.link is not None:
            end_effector["link"] = j.link
        if j.world_from_base is not None:
            end_effector["world_from_base"] = ref(j.world_from_base)
    elif ee.pose is not None:
        end_effector = {"pose": ref(ee.pose)}
    else:
        end_effector = {
            "position": ref(ee.position),
            "rotation": ref(ee.rotation),
            "rotation_convention": ee.rotation_convention,
            "degrees": ee.degrees,
        }
    g = spec.gripper
    gripper: dict[str, Any] = {"key": ref(g.key), "threshold": g.threshold, "open_when": g.open_when}
    gripper |= {"reduce": g.reduce, "width_scale": g.width_scale, "width_reduce": g.width_reduce}
    if g.width is not None:
        gripper["width"] = ref(g.width)
    document = {"cameras": cameras, "end_effector": end_effector, "gripper": gripper}
    a = spec.actions
    if a is not None:
        document["actions"] = {"key": ref(a.key), "kind": a.kind, "scale_m": a.scale_m, "horizon": a.horizon}
        if a.world_from_base is not None:
            document["actions"]["world_from_base"] = ref(a.world_from_base)
    return document


def load_spec(path: str | Path) -> Spec:
    """Read a TOML spec file (``file:`` references resolve relative to its folder)."""
    from aimbot.io import read_text

    path = Path(path)
    try:
        data = tomllib.loads(read_text(path, "spec", "a TOML spec file (see aimbot inspect)"))
    except tomllib.TOMLDecodeError as e:
        raise SpecError(f"spec: {path} is not valid TOML ({e}); fix the file") from e
    return replace(parse_spec(data, source=str(path), base=path.parent), path=path.resolve())


#: How messages name the spec a dataset records of its own columns.
OWN_SPEC_SOURCE = 'aimbot["drawable"]["spec"] (the dataset\'s own)'


def own_spec(metadata: Mapping[str, Any]) -> tuple[Spec, bool] | None:
    """The spec an ``aimbot augment`` output records of its own columns (``aimbot["drawable"]``) and whether
    its RGB columns already carry cues; None when the dataset records none."""
    record = metadata.get("aimbot")
    drawable = record.get("drawable") if isinstance(record, Mapping) else None
    document = drawable.get("spec") if isinstance(drawable, Mapping) else None
    if not isinstance(document, Mapping):
        return None
    assert isinstance(drawable, Mapping)
    return parse_spec(document, source=OWN_SPEC_SOURCE), bool(drawable.get("rgb_has_cues", False))


def spec_path_for(destination: str | os.PathLike[str]) -> Path:
    """Where :func:`aimbot.datasets.regenerate.regenerate_dataset` writes the spec of ``destination``:
    ``<stem>.aimbot.toml`` beside it."""
    path = Path(destination)
    return path.with_name(path.stem + ".aimbot.toml")


def dataset_spec(
    dataset: str | Path, spec_path: str | Path | None, metadata: Mapping[str, Any]
) -> tuple[Spec, bool] | None:
    """The spec to use with ``dataset`` and whether its RGB columns already carry cues, as ``aimbot view``,
    ``inspect`` and ``augment`` look for it, in this order: ``spec_path`` (``--spec``); the dataset's own
    (an ``aimbot augment`` output, :func:`own_spec`); the ``<stem>.aimbot.toml`` that ``aimbot regenerate``
    writes beside an HDF5 file; None when there is none.
    """
    if spec_path is not None:
        return load_spec(spec_path), False
    own = own_spec(metadata)
    if own is not None:
        return own
    beside = spec_path_for(dataset)
    if Path(dataset).is_file() and beside.is_file():
        return load_spec(beside), False
    return None


# ----------------------------------------------------------------------------------------------
# references


def _split(ref: str) -> tuple[str, slice | int | None]:
    m = _REF.match(ref)
    if m is None:
        raise SpecError(f"reference {ref!r} is not 'key', 'key[i]' or 'key[a:b]'")
    key, a, b = m.group("key"), m.group("a"), m.group("b")
    if a is None and b is None and "[" not in ref:
        return key, None
    if ":" not in ref[len(key) :]:
        return key, int(a or 0)
    return key, slice(int(a) if a else None, int(b) if b else None)


def column_of(ref: Ref | None, *, whole: bool = False) -> str | None:
    """The dataset column a reference reads (``"state[0:3]"`` -> ``"state"``); None for an inline value, an
    ``attr:`` / ``file:`` / ``plane:`` entry, or (with ``whole``) a sliced reference."""
    if not isinstance(ref, str) or ref.startswith(("attr:", "file:", "plane:")):
        return None
    key, index = _split(ref)
    return None if whole and index is not None else key


#: The entries of each spec table that hold references (columns, ``attr:``, inline values), by table.
REFERENCE_ENTRIES = {
    "cameras": ("rgb", "depth", "K", "cam_from_world", "world_from_cam", "ee_from_cam"),
    "end_effector": ("position", "rotation", "pose", "joints", "link_from_ee", "world_from_base"),
    "gripper": ("key", "width"),
    "actions": ("key", "world_from_base"),
}


def renamed_document(document: Mapping[str, Any], rename: Any) -> dict[str, Any]:
    """A :func:`spec_document` whose column references go through ``rename`` (source column -> output column, e.g.
    :meth:`aimbot.datasets.lerobot.LeRobotNames.rename`), slices kept: ``"state[0:3]"`` ->
    ``"observation.state[0:3]"``."""

    def ref(value: Any) -> Any:
        key = column_of(value)
        return value if key is None else rename(key) + value[len(key) :]

    def table(entry: Mapping[str, Any], refs: tuple[str, ...]) -> dict[str, Any]:
        return {k: ref(v) if k in refs else v for k, v in entry.items()}

    out = dict(document)
    out["cameras"] = {n: table(c, REFERENCE_ENTRIES["cameras"]) for n, c in document["cameras"].items()}
    for name in ("end_effector", "gripper", "actions"):
        if name in document:
            out[name] = table(document[name], REFERENCE_ENTRIES[name])
    return out


def ref_shape(
    ref: Ref, features: Mapping[str, FeatureInfo], metadata: Mapping[str, Any] | None = None
) -> tuple[tuple[int, ...], bool] | None:
    """Per-frame shape of a reference and whether it is per-frame; None if it cannot be found.

    Column features are per-frame; inline arrays and ``attr:`` values are static.
    """
    if isinstance(ref, np.ndarray):
        return ref.shape, False
    if ref.startswith("attr:"):
        if metadata is None or ref[5:] not in metadata:
            return None
        return np.shape(metadata[ref[5:]]), False
    key, index = _split(ref)
    if key not in features:
        return None
    shape = features[key].shape
    if index is None:
        return shape, True
    rows = np.empty(shape[0] if shape else 1)[index]
    return (np.shape(rows) + tuple(shape[1:])), True


def resolve(ref: Ref, episode: Episode, metadata: Mapping[str, Any] | None = None, *, what: str = "") -> np.ndarray:
    """Value of a reference for an episode: per-frame ``(T, ...)`` or static.

    Raises:
        DatasetError: naming the episode and the key when the column or attribute is missing.
    """
    if isinstance(ref, np.ndarray):
        return ref
    if ref.startswith("attr:"):
        name = ref[5:]
        if name in episode.attrs:
            return np.asarray(episode.attrs[name], dtype=np.float64)
        if metadata is not None and name in metadata:
            return np.asarray(metadata[name], dtype=np.float64)
        raise dataset_error(what or "spec", episode.index, ref, "attribute not found in the episode or the dataset")
    key, index = _split(ref)
    if key not in episode.columns:
        raise dataset_error(what or "spec", episode.index, key, "column missing from the episode")
    value = episode.columns[key]
    if index is None:
        return value
    return value[:, index] if isinstance(index, slice) else value[:, index]


def reorient(images: np.ndarray, orientation: str, *, channels: bool = True) -> np.ndarray:
    """Undo (or, identically, apply) an image orientation.

    ``images`` is ``(..., H, W, C)`` with ``channels=True`` (RGB ``(T, H, W, 3)``) or
    ``(..., H, W)`` with ``channels=False`` (depth ``(T, H, W)``). ``flip_vertical`` reverses rows,
    ``flip_horizontal`` columns, ``rotate_180`` both; each is its own inverse. Returns a view.
    """
    h = images.ndim - (3 if channels else 2)
    if orientation == "none":
        return images
    if orientation == "flip_vertical":
        return np.flip(images, axis=h)
    if orientation == "flip_horizontal":
        return np.flip(images, axis=h + 1)
    if orientation == "rotate_180":
        return np.flip(images, axis=(h, h + 1))
    raise ValueError(f"orientation: {orientation!r} is not one of {', '.join(ORIENTATIONS)}")


# ----------------------------------------------------------------------------------------------
# validation


def _expect(
    errors: list[str],
    where: str,
    ref: Ref | None,
    features: Mapping[str, FeatureInfo],
    metadata: Mapping[str, Any] | None,
    sizes: tuple[tuple[int, ...], ...],
) -> None:
    if ref is None:
        return
    found = ref_shape(ref, features, metadata)
    label = ref if isinstance(ref, str) else "inline value"
    if found is None:
        kind = "attribute" if isinstance(ref, str) and ref.startswith("attr:") else "key"
        errors.append(f"{where}: {kind} {label!r} not found in the dataset")
        return
    shape, _ = found
    if not any(shape == s for s in sizes):
        want = " or ".join(str(s) for s in sizes)
        errors.append(f"{where}: {label!r} has per-frame shape {shape}, expected {want}")


def depth_plane(depth: str, where: str) -> Any:
    """The :class:`aimbot.depth_free.Plane` of a ``depth = "plane:..."`` entry, None for a column key.

    Raises:
        SpecError: naming ``where``, for a ``plane:`` entry that does not parse.
    """
    if not depth.startswith("plane:"):
        return None
    from aimbot.depth_free import Plane
    from aimbot.errors import InputError

    try:
        return Plane.from_spec(depth[len("plane:") :])
    except InputError as error:
        raise SpecError(f"{where}: {error}") from None


def check_spec(spec: Spec, features: Mapping[str, FeatureInfo], metadata: Mapping[str, Any] | None = None) -> list[str]:
    """Check a spec against a dataset's features; returns the problems (empty when it fits).

    Each message names the spec entry and the key, and says what is missing or which shape /
    dtype was found and expected. With ``metadata``, a camera ``orientation`` that disagrees with the
    image layout the dataset records (:func:`check_recorded_layouts`) is a problem too.
    """
    errors: list[str] = []
    for name, cam in spec.cameras.items():
        w = f"cameras.{name}"
        rgb = features.get(cam.rgb)
        hw: tuple[int, ...] | None = None
        if rgb is None:
            errors.append(f"{w}.rgb: key {cam.rgb!r} not found in the dataset")
        elif rgb.kind not in ("image", "video") or len(rgb.shape) != 3 or rgb.shape[2] != 3 or rgb.dtype != "uint8":
            errors.append(f"{w}.rgb: {cam.rgb!r} is {rgb.kind} {rgb.dtype} {rgb.shape}, expected uint8 RGB (H, W, 3)")
        else:
            hw = rgb.shape[:2]
            size = cam.calibrated_size
            if size is not None and (hw[1], hw[0]) != size:
                errors.append(
                    f"{w}.K: the intrinsics are for {size[0]}x{size[1]} images, but rgb {cam.rgb!r} is "
                    f"{hw[1]}x{hw[0]}; scale them to the stored images (or point at the matching calibration)"
                )
        depth = features.get(cam.depth)
        if depth_plane(cam.depth, f"{w}.depth") is not None:
            pass  # made from the camera, not read
        elif depth is None:
            errors.append(f"{w}.depth: key {cam.depth!r} not found in the dataset")
        else:
            dshape = depth.shape[:2] if len(depth.shape) == 3 and depth.shape[2] == 1 else depth.shape
            if len(dshape) != 2:
                errors.append(
                    f"{w}.depth: {cam.depth!r} has per-frame shape {depth.shape}, expected (H, W) or (H, W, 1)"
                )
            elif hw is not None and tuple(dshape) != tuple(hw):
                errors.append(
                    f"{w}.depth: {cam.depth!r} is {tuple(dshape)} but rgb {cam.rgb!r} is {tuple(hw)}; "
                    "depth must be pixel-aligned with the RGB image"
                )
            if np.dtype(depth.dtype).kind in "ui" and cam.depth_scale is None:
                errors.append(f'{w}.depth: {cam.depth!r} is {depth.dtype}; set depth_unit = "mm" or depth_scale')
        _expect(errors, f"{w}.K", cam.K, features, metadata, ((3, 3), (9,)))
        for pose in ("cam_from_world", "world_from_cam", "ee_from_cam"):
            _expect(errors, f"{w}.{pose}", getattr(cam, pose), features, metadata, ((4, 4), (16,)))
    ee = spec.end_effector
    if ee.joints is not None:
        errors += _check_joints(ee.joints, features, metadata)
    elif ee.pose is not None:
        _expect(errors, "end_effector.pose", ee.pose, features, metadata, ((4, 4), (16,)))
    else:
        _expect(errors, "end_effector.position", ee.position, features, metadata, ((3,),))
        conv = ee.rotation_convention
        sizes = {"quat_xyzw": ((4,),), "quat_wxyz": ((4,),), "axis_angle": ((3,),), "matrix": ((3, 3), (9,))}
        _expect(errors, "end_effector.rotation", ee.rotation, features, metadata, sizes.get(conv, ((3,),)))
    g = spec.gripper
    for entry, ref, how in (("key", g.key, g.reduce), ("width", g.width, g.width_reduce)):
        if ref is None:
            continue
        found = ref_shape(ref, features, metadata)
        if found is None:
            errors.append(f"gripper.{entry}: key {ref!r} not found in the dataset")
            continue
        n = int(np.prod(found[0])) if found[0] else 1
        if how == "difference" and n != 2:
            errors.append(f"gripper.{entry}: {ref!r} has {n} values per frame; reduce 'difference' needs 2")
    a = spec.actions
    if a is not None:
        found = ref_shape(a.key, features, metadata)
        if found is None or not found[1]:
            errors.append(f"actions.key: column {_label(a.key)!r} not found in the dataset")
        elif len(found[0]) != 1 or found[0][0] < 3:
            errors.append(f"actions.key: {_label(a.key)!r} has per-frame shape {found[0]}, expected (D,) with D >= 3")
        _expect(errors, "actions.world_from_base", a.world_from_base, features, metadata, ((4, 4), (16,)))
    if metadata is not None:
        errors += check_recorded_layouts(spec, metadata)
    return errors


def _check_joints(j: JointsSpec, features: Mapping[str, FeatureInfo], metadata: Mapping[str, Any] | None) -> list[str]:
    """Problems of the joint form: the model cannot be built, or the joint column does not fit it."""
    from aimbot.errors import InputError
    from aimbot.robot.kinematics import kinematic_model

    errors: list[str] = []
    try:
        model = kinematic_model(j.robot, link=j.link)
    except InputError as error:
        return [f"end_effector.{error}"]
    _expect(errors, "end_effector.joints", j.key, features, metadata, ((len(model.joint_names),),))
    _expect(errors, "end_effector.link_from_ee", j.link_from_ee, features, metadata, ((4, 4), (16,)))
    _expect(errors, "end_effector.world_from_base", j.world_from_base, features, metadata, ((4, 4), (16,)))
    return errors


def validate_spec(spec: Spec, features: Mapping[str, FeatureInfo], metadata: Mapping[str, Any] | None = None) -> None:
    """Raise :class:`SpecError` listing every problem :func:`check_spec` finds."""
    errors = check_spec(spec, features, metadata)
    if errors:
        raise SpecError(f"spec: {spec.source} does not fit the dataset ({'; '.join(errors)}); fix the keys and "
                        "shapes it names (aimbot inspect DATASET lists the dataset's features)")  # fmt: skip


def orientation_layout(orientation: str) -> str:
    """The named image layout (:data:`aimbot.sim.orientation.IMAGE_LAYOUTS`) of images stored in a spec
    ``orientation``.

    Convention:
        ``"none"`` (upright, top-down) is ``"flipud"``, ``"flip_vertical"`` ``"opengl"`` (bottom-up, as
        MuJoCo renders), ``"flip_horizontal"`` ``"rot180"`` (openpi / LeRobot / OpenVLA), ``"rotate_180"``
        ``"flipud_rot180"``.
    """
    from aimbot.sim.orientation import layout_from_flips

    if orientation not in ORIENTATIONS:
        raise ValueError(f"orientation: {orientation!r} is not one of {', '.join(ORIENTATIONS)}")
    return layout_from_flips(
        orientation in ("flip_vertical", "rotate_180"), orientation in ("flip_horizontal", "rotate_180")
    )


def layout_orientation(layout: str) -> str:
    """The spec ``orientation`` of images in the named ``layout`` (inverse of :func:`orientation_layout`)."""
    return next(o for o in ORIENTATIONS if orientation_layout(o) == layout)


def recorded_layout(metadata: Mapping[str, Any], rgb_key: str) -> tuple[str, str] | None:
    """The image layout a dataset's metadata records for its column ``rgb_key``, and where it says so.

    Reads ``aimbot["image_layout"][rgb_key]`` (written by ``aimbot augment``), else the whole-file
    ``aimbot_regenerate["image_layout"]`` (written by ``aimbot regenerate``). Returns
    ``(layout, "metadata key")`` or None when nothing is recorded.
    """
    record = metadata.get("aimbot")
    layouts = record.get("image_layout") if isinstance(record, Mapping) else None
    if isinstance(layouts, Mapping) and isinstance(layouts.get(rgb_key), str):
        return str(layouts[rgb_key]), f'aimbot["image_layout"][{rgb_key!r}]'
    regenerated = metadata.get("aimbot_regenerate")
    layout = regenerated.get("image_layout") if isinstance(regenerated, Mapping) else None
    if isinstance(layout, str):
        return layout, 'aimbot_regenerate["image_layout"]'
    return None


def check_recorded_layouts(spec: Spec, metadata: Mapping[str, Any]) -> list[str]:
    """Problems where a camera's spec ``orientation`` disagrees with the layout the dataset records
    (:func:`recorded_layout`); empty when they agree or nothing is recorded."""
    problems = []
    for name, cam in spec.cameras.items():
        recorded = recorded_layout(metadata, cam.rgb)
        if recorded is not None and recorded[0] != orientation_layout(cam.orientation):
            problems.append(
                f"cameras.{name}.orientation: is {cam.orientation!r} (layout {orientation_layout(cam.orientation)!r}), "
                f"but the dataset's {recorded[1]} says its images are {recorded[0]!r}; "
                f'set orientation = "{layout_orientation(recorded[0])}"'
            )
    return problems


# ----------------------------------------------------------------------------------------------
# building core inputs


@dataclass(frozen=True, eq=False)
class CameraInputs:
    """One camera's inputs for a whole episode, upright.

    Attributes:
        rgb: ``(T, H, W, 3)`` uint8, upright (stored orientation undone).
        depth: ``(T, H, W)`` as stored (metres, or integer units with ``depth_scale``), upright.
        camera: :class:`aimbot.Camera`; ``cam_from_world`` is ``(T, 4, 4)`` for a moving camera.
        kind: ``"fixed"`` or ``"wrist"``.
        depth_scale: metres per depth unit (None for metres).
        orientation: the stored orientation (pass augmented images through :func:`reorient`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    camera: Any
    kind: Literal["fixed", "wrist"]
    depth_scale: float | None
    orientation: str


def _per_frame(value: np.ndarray, shape: tuple[int, ...], n: int, where: str, episode: int, key: str) -> np.ndarray:
    """Broadcast a static value or check a per-frame one; returns ``(n, *shape)`` float64."""
    v = np.asarray(value, dtype=np.float64)
    size = int(np.prod(shape))
    if v.size == size:
        return np.broadcast_to(v.reshape(shape), (n, *shape))
    if v.ndim >= 1 and v.shape[0] == n and v[0].size == size:
        return v.reshape((n, *shape))
    raise dataset_error(
        where, episode, key, f"has shape {v.shape}, expected {shape} or ({n}, {', '.join(map(str, shape))})"
    )


def _reduce(value: np.ndarray, how: str, n: int, where: str, episode: int, key: str) -> np.ndarray:
    """Per-frame values ``(n, k)`` -> one number per frame: ``first``, ``mean``, ``sum``,
    ``difference`` (``v[0] - v[1]``, e.g. a parallel gripper's finger positions -> opening) or ``min_abs``
    (the smallest ``|v|``: above a threshold when every finger joint is, the official LIBERO open rule)."""
    values = np.asarray(value, dtype=np.float64)
    if values.ndim == 0 or values.shape[0] != n:
        raise dataset_error(where, episode, key, f"has shape {values.shape}; expected one value (or more) per frame")
    values = values.reshape(n, -1)
    if how == "first":
        return values[:, 0]
    if how == "mean":
        return values.mean(axis=1)
    if how == "sum":
        return values.sum(axis=1)
    if how == "min_abs":
        return np.abs(values).min(axis=1)
    if values.shape[1] != 2:
        raise dataset_error(where, episode, key, f"has {values.shape[1]} values per frame; 'difference' needs 2")
    return values[:, 0] - values[:, 1]


def _label(ref: Ref) -> str:
    return ref if isinstance(ref, str) else "inline value"


def _resolve_per_frame(
    ref: Ref, shape: tuple[int, ...], episode: Episode, metadata: Mapping[str, Any] | None, where: str
) -> np.ndarray:
    """:func:`resolve` then :func:`_per_frame`: ``(T, *shape)`` float64, errors naming the reference."""
    value = resolve(ref, episode, metadata, what=where)
    return _per_frame(value, shape, episode.length, where, episode.index, _label(ref))


def _joint_poses(j: JointsSpec, episode: Episode, metadata: Mapping[str, Any] | None, where: str) -> np.ndarray:
    """``world_from_ee`` ``(T, 4, 4)`` of the episode's joint column through the spec's robot model."""
    from aimbot.errors import InputError
    from aimbot.robot.kinematics import joint_forward_kinematics, kinematic_model

    try:
        model = kinematic_model(j.robot, link=j.link)
    except InputError as error:
        raise SpecError(f"{where}: end_effector.{error}") from None
    joints = np.asarray(resolve(j.key, episode, metadata, what=where), dtype=np.float64)
    if joints.ndim != 2 or joints.shape != (episode.length, len(model.joint_names)):
        raise dataset_error(
            where, episode.index, _label(j.key),
            f"has shape {joints.shape}, expected ({episode.length}, {len(model.joint_names)}): {model.name}'s joints "
            f"{', '.join(model.joint_names)}",
        )  # fmt: skip
    link_from_ee = _resolve_per_frame(j.link_from_ee, (4, 4), episode, metadata, where)[0]
    world_from_base = (
        None
        if j.world_from_base is None
        else _resolve_per_frame(j.world_from_base, (4, 4), episode, metadata, where)[0]
    )
    return joint_forward_kinematics(model, joints, link_from_ee, world_from_base)


def end_effector_poses(spec: Spec, episode: Episode, metadata: Mapping[str, Any] | None = None) -> Any:
    """The episode's end-effector states as a batched :class:`aimbot.EndEffector` (``T`` frames).

    Convention: rotation conventions as in ``docs/conventions.md`` (quaternion order explicit,
    SciPy Euler axes, axis-angle in radians); the gripper is open where
    ``reduce(values) > threshold`` (``open_when = "above"``) or ``< threshold`` (``"below"``).
    """
    import aimbot

    n, where, i = episode.length, spec.source, episode.index
    ee = spec.end_effector
    if ee.joints is not None:
        pose = _joint_poses(ee.joints, episode, metadata, where)
        position, rotation = pose[:, :3, 3], pose[:, :3, :3]
    elif ee.pose is not None:
        pose = _resolve_per_frame(ee.pose, (4, 4), episode, metadata, where)
        position, rotation = pose[:, :3, 3], pose[:, :3, :3]
    else:
        assert ee.position is not None and ee.rotation is not None
        position = _resolve_per_frame(ee.position, (3,), episode, metadata, where)
        raw = resolve(ee.rotation, episode, metadata, what=where)
        conv, label = ee.rotation_convention, _label(ee.rotation)
        if conv.startswith("quat_"):
            rotation = aimbot.quat_to_matrix(_per_frame(raw, (4,), n, where, i, label), order=conv[5:])
        elif conv == "axis_angle":
            rotation = aimbot.axis_angle_to_matrix(_per_frame(raw, (3,), n, where, i, label))
        elif conv == "matrix":
            rotation = _per_frame(raw, (3, 3), n, where, i, label)
        else:
            rotation = aimbot.euler_to_matrix(
                _per_frame(raw, (3,), n, where, i, label), axes=conv[6:], degrees=ee.degrees
            )
    g = spec.gripper
    x = _reduce(resolve(g.key, episode, metadata, what=where), g.reduce, n, where, i, _label(g.key))
    is_open = x > g.threshold if g.open_when == "above" else x < g.threshold
    width = None
    if g.width is not None:
        raw_w = resolve(g.width, episode, metadata, what=where)
        width = np.abs(_reduce(raw_w, g.width_reduce, n, where, i, _label(g.width))) * g.width_scale
    return aimbot.EndEffector.from_rotation_matrix(position, rotation, is_open, gripper_width_m=width)


def episode_inputs(
    spec: Spec, episode: Episode, metadata: Mapping[str, Any] | None = None
) -> tuple[dict[str, CameraInputs], Any]:
    """All AimBot inputs of an episode: per camera :class:`CameraInputs` and the batched EE.

    Feed ``render_batch(c.rgb, c.depth, c.camera, ee, kind=c.kind, style=style, depth_scale=c.depth_scale)``
    and store ``reorient(result, c.orientation)``.

    Raises:
        DatasetError: naming the episode and the key for a missing column or a wrong shape.
    """
    import aimbot

    where, i = spec.source, episode.index
    ee = end_effector_poses(spec, episode, metadata)
    cams: dict[str, CameraInputs] = {}
    for name, cam in spec.cameras.items():
        rgb = resolve(cam.rgb, episode, metadata, what=where)
        plane = depth_plane(cam.depth, f"{where}: cameras.{name}.depth")
        if rgb.ndim != 4 or rgb.shape[3] != 3 or rgb.dtype != np.uint8:
            raise dataset_error(where, i, cam.rgb, f"is {rgb.dtype} {rgb.shape}, expected (T, H, W, 3) uint8")
        depth = rgb[..., 0] if plane is not None else resolve(cam.depth, episode, metadata, what=where)  # plane: later
        if depth.ndim == 4 and depth.shape[3] == 1:
            depth = depth[..., 0]
        if depth.shape != rgb.shape[:3]:
            raise dataset_error(
                where,
                i,
                cam.depth,
                f"has shape {depth.shape}, expected {rgb.shape[:3]} (pixel-aligned with {cam.rgb!r})",
            )
        k_all = _resolve_per_frame(cam.K, (3, 3), episode, metadata, where)
        if not np.allclose(k_all, k_all[0]):
            raise dataset_error(
                where, i, _label(cam.K), "intrinsics change within the episode; aimbot needs one K per camera"
            )
        if cam.cam_from_world is not None:
            cam_from_world = _resolve_per_frame(cam.cam_from_world, (4, 4), episode, metadata, where)
        elif cam.world_from_cam is not None:
            world_from_cam = _resolve_per_frame(cam.world_from_cam, (4, 4), episode, metadata, where)
            cam_from_world = aimbot.invert_rigid(world_from_cam)
        else:
            assert cam.ee_from_cam is not None
            ee_from_cam = _resolve_per_frame(cam.ee_from_cam, (4, 4), episode, metadata, where)
            cam_from_world = aimbot.invert_rigid(ee.world_from_ee @ ee_from_cam)
        static = bool(np.allclose(cam_from_world, cam_from_world[0]))
        camera = aimbot.Camera(
            k_all[0],
            cam_from_world[0] if static else np.ascontiguousarray(cam_from_world),
            rgb.shape[2],
            rgb.shape[1],
        )
        if plane is None:
            depth = np.ascontiguousarray(reorient(depth, cam.orientation, channels=False))
        else:  # made upright from the camera; one image broadcast over a static camera's frames (not copied)
            from aimbot.depth_free import plane_depth

            made = plane_depth(camera, plane)
            depth = made if camera.num_frames is not None else np.broadcast_to(made, rgb.shape[:3])
        cams[name] = CameraInputs(
            rgb=np.ascontiguousarray(reorient(rgb, cam.orientation)),
            depth=depth,
            camera=camera,
            kind=cam.kind,
            depth_scale=cam.depth_scale,
            orientation=cam.orientation,
        )
    return cams, ee


def frame_inputs(
    spec: Spec, episode: Episode, t: int, metadata: Mapping[str, Any] | None = None
) -> tuple[dict[str, Any], Any]:
    """Inputs of frame ``t``: ``({camera name: aimbot.View}, aimbot.EndEffector)``, upright images.

    Built from :func:`episode_inputs` (one code path); for whole episodes prefer that one.
    """
    import aimbot

    cams, ee = episode_inputs(spec, episode, metadata)
    views = {}
    for name, c in cams.items():
        cfw = c.camera.cam_from_world
        camera = c.camera if cfw.ndim == 2 else aimbot.Camera(c.camera.K, cfw[t], c.camera.width, c.camera.height)
        views[name] = aimbot.View(c.rgb[t], c.depth[t], camera, kind=c.kind, depth_scale=c.depth_scale)
    width = None if ee.gripper_width_m is None else float(np.asarray(ee.gripper_width_m)[t])
    frame_ee = aimbot.EndEffector(
        ee.position[t], ee.quat[t], bool(ee.is_open[t]), quat_order=ee.quat_order, gripper_width_m=width
    )
    return views, frame_ee


def episode_actions(spec: Spec, episode: Episode, metadata: Mapping[str, Any] | None = None) -> tuple[np.ndarray, Any]:
    """The episode's actions ``(T, D)`` float64 and the static base pose ``(4, 4)`` (None: identity) of the
    spec's ``[actions]`` table (:class:`ActionsSpec`).

    Raises:
        SpecError: the spec has no ``[actions]`` table.
        DatasetError: naming the episode and the key of a missing or malformed column.
    """
    a = spec.actions
    if a is None:
        raise SpecError(f"spec: {spec.source} has no [actions] table; add one (key, kind, scale_m) to draw a chunk cue")
    where, i = spec.source, episode.index
    actions = np.asarray(resolve(a.key, episode, metadata, what=where), dtype=np.float64)
    if actions.ndim != 2 or actions.shape[0] != episode.length or actions.shape[1] < 3:
        raise dataset_error(where, i, _label(a.key), f"has shape {actions.shape}, expected ({episode.length}, D >= 3)")
    if a.world_from_base is None:
        return actions, None
    pose = _resolve_per_frame(a.world_from_base, (4, 4), episode, metadata, where)
    if not np.allclose(pose, pose[0]):
        raise dataset_error(where, i, _label(a.world_from_base), "changes within the episode; give one base pose")
    return actions, pose[0]
