"""Reading the files the ``aimbot`` commands take (JSON cameras and end-effectors, RGB and depth images)
and writing their outputs.

One validation layer for every command: each problem raises :class:`~aimbot.errors.InputError` whose
message reads ``<argument>: <problem>; <fix>`` (the CLI prints it after ``aimbot <command>: error:``
and exits with 2). Outputs are checked before any work (:func:`output_file`) and written through
:func:`write_output`, which creates nothing until the write starts and removes what it made if the
write fails, so a failed command leaves nothing half-written behind.
"""

from __future__ import annotations

import json
import os
import secrets
import stat
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.camera import Camera
from aimbot.end_effector import EndEffector
from aimbot.errors import OS_ERROR_FIX, check_known_keys, fail, key_path

CAMERA_POSE_KEYS = ("cam_from_world", "world_from_cam", "pose6")
EE_ROTATION_KEYS = ("quat", "matrix", "rotation", "euler", "axis_angle")
# Shapes of the array fields of the camera and end-effector JSON formats.
ARRAY_SHAPES: dict[str, tuple[int, ...]] = {
    "K": (3, 3),
    "cam_from_world": (4, 4),
    "world_from_cam": (4, 4),
    "pose6": (6,),
    "position": (3,),
    "quat": (4,),
    "matrix": (4, 4),
    "rotation": (3, 3),
    "euler": (3,),
    "axis_angle": (3,),
}
NPY_MAGIC = b"\x93NUMPY"
# Filesystems that do not answer pathconf: the usual limits of Linux and macOS.
DEFAULT_NAME_MAX, DEFAULT_PATH_MAX = 255, 4096


# --------------------------------------------------------------------------- input files


def input_file(path: str | os.PathLike[str], argument: str, expected: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` after checking it names an existing, non-empty regular file.

    Args:
        path: the file given by the user.
        argument: the argument to name in the error (``"--rgb"``, ``"camera"``).
        expected: what the file should be, for the fix (``"a PNG or JPEG image"``).

    Raises:
        InputError: the file is missing, a directory, not a regular file, unreadable or empty.
    """
    p = Path(path)
    try:
        status = p.stat()
    except FileNotFoundError:
        raise fail(argument, f"{p} does not exist", f"pass the path of {expected}") from None
    except OSError as error:
        raise fail(argument, f"cannot open {p} ({error.strerror})", f"pass the path of {expected}") from None
    if stat.S_ISDIR(status.st_mode):
        raise fail(argument, f"{p} is a directory", f"pass the path of {expected}, not a folder")
    if not stat.S_ISREG(status.st_mode):
        raise fail(argument, f"{p} is not a regular file", f"pass the path of {expected}")
    if status.st_size == 0:
        raise fail(argument, f"{p} is empty", f"pass {expected}")
    if not os.access(p, os.R_OK):
        raise fail(argument, f"cannot read {p} (permission denied)", f"pass {expected} you can read")
    return p


def read_text(path: str | os.PathLike[str], argument: str, expected: str) -> str:
    """The UTF-8 text of the file at ``path`` (checked by :func:`input_file`).

    Raises:
        InputError: naming ``argument`` when the file is missing, empty, a directory or binary.
    """
    p = input_file(path, argument, expected)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise fail(argument, f"{p} is not a text file (it holds binary data)", f"pass {expected}") from None
    except OSError as error:
        raise fail(argument, f"cannot read {p} ({error.strerror})", f"pass {expected}") from None


def read_json_object(
    source: str | os.PathLike[str] | Mapping[str, Any], argument: str, expected: str = "a JSON file"
) -> Mapping[str, Any]:
    """The JSON object in the file ``source`` (or ``source`` itself when it is already a mapping).

    Raises:
        InputError: naming ``argument`` when the file cannot be read, is not JSON or holds no object.
    """
    if isinstance(source, Mapping):
        return source
    text = read_text(source, argument, expected)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as error:
        raise fail(argument, f"{source} is not valid JSON ({error})", "fix the file") from None
    if not isinstance(data, Mapping):
        raise fail(argument, f"{source} holds {_kind(data)}, not an object", "write a JSON object {...}")
    return data


def hdf5_file(path: str | os.PathLike[str], argument: str, expected: str = "a robomimic/LIBERO .hdf5 file") -> Path:
    """``path`` after checking (:func:`input_file`, then its signature) that it is an HDF5 file.

    Raises:
        InputError: naming ``argument`` when the file is missing, empty, a directory or not HDF5.
    """
    import h5py

    p = input_file(path, argument, expected)
    if not h5py.is_hdf5(p):
        raise fail(argument, f"{p} is not an HDF5 file (no HDF5 signature)", f"pass {expected}")
    return p


# --------------------------------------------------------------------------- JSON fields


def _kind(value: Any) -> str:
    """The JSON type of ``value`` in words: "a string", "null", ..."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list | tuple):
        return "an array"
    return "an object" if isinstance(value, Mapping) else f"a {type(value).__name__}"


def _show(value: Any) -> str:
    """``value`` as JSON, shortened to one readable line."""
    text = json.dumps(value, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def _all_numbers(value: Any) -> bool:
    """Whether ``value`` is a number or (nested) arrays of numbers; booleans and strings are not numbers."""
    if isinstance(value, list | tuple):
        return all(_all_numbers(item) for item in value)
    return isinstance(value, int | float) and not isinstance(value, bool)


def numbers_array(value: Any, argument: str, name: str, *shapes: tuple[int, ...]) -> np.ndarray:
    """``value`` (parsed JSON/YAML) as a float64 array of one of ``shapes``.

    Args:
        value: the parsed value.
        argument: the argument to name in the error (``"camera"``, ``"cell.json: cameras.front"``).
        name: how to call the value in the message (``'"K"'``).
        shapes: the accepted shapes.

    Raises:
        InputError: the value is not an array of numbers (strings, null, booleans), is ragged, or has
        none of ``shapes``.
    """
    wanted = " or ".join("x".join(map(str, shape)) if len(shape) > 1 else f"{shape[0]} numbers" for shape in shapes)
    fix = f"give {name} as {wanted} (JSON numbers, nested arrays row by row)"
    if not _all_numbers(value):
        raise fail(argument, f"{name} is {_show(value)} ({_kind(value)}), not {wanted} of numbers", fix)
    try:
        array = np.asarray(value, dtype=np.float64)
    except ValueError:
        raise fail(argument, f"{name} is ragged (rows of different lengths): {_show(value)}", fix) from None
    if array.shape not in shapes:
        raise fail(argument, f"{name} has shape {array.shape}, expected {' or '.join(map(str, shapes))}", fix)
    return array


def json_array(data: Mapping[str, Any], key: str, argument: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """``data[key]`` as a float64 array of ``shape`` (default: the shape :data:`ARRAY_SHAPES` gives
    ``key``), checked by :func:`numbers_array`."""
    return numbers_array(data[key], argument, f'"{key}"', shape or ARRAY_SHAPES[key])


def json_number(data: Mapping[str, Any], key: str, argument: str) -> float:
    """``data[key]``: a JSON number (not a string, boolean or null)."""
    value = data[key]
    if not _all_numbers(value) or isinstance(value, list | tuple):
        raise fail(argument, f'"{key}" is {_show(value)} ({_kind(value)})', f'give "{key}" as a number')
    return float(value)


def json_boolean(data: Mapping[str, Any], key: str, argument: str, default: bool) -> bool:
    """``data[key]`` (``default`` when absent), which must be a JSON boolean (``true``/``false``).

    A string such as ``"false"`` is rejected rather than read as true.
    """
    value = data.get(key, default)
    if not isinstance(value, bool):
        raise fail(argument, f'"{key}" is {_show(value)} ({_kind(value)})',
                   f'write "{key}": true or false (a JSON boolean, without quotes)')  # fmt: skip
    return value


def json_size(data: Mapping[str, Any], key: str, argument: str) -> int:
    """``data[key]``: a positive JSON integer (pixels); ``640`` and ``640.0`` pass, ``"640"`` and null do not."""
    value = data[key]
    whole = isinstance(value, int | float) and not isinstance(value, bool) and float(value).is_integer()
    if not whole or value < 1:
        raise fail(
            argument, f'"{key}" is {_show(value)} ({_kind(value)})', f'give "{key}" in pixels as a positive integer'
        )
    return int(value)


def json_string(data: Mapping[str, Any], key: str, argument: str, default: str) -> str:
    """``data[key]`` (``default`` when absent), which must be a JSON string."""
    value = data.get(key, default)
    if not isinstance(value, str):
        raise fail(
            argument, f'"{key}" is {_show(value)} ({_kind(value)})', f'give "{key}" as a string, e.g. "{default}"'
        )
    return value


def json_optional_number(data: Mapping[str, Any], key: str, argument: str) -> float | None:
    """``data[key]`` as a float, or None when absent or null."""
    return None if data.get(key) is None else json_number(data, key, argument)


def _source_label(argument: str, source: str | os.PathLike[str] | Mapping[str, Any]) -> str:
    """What errors about a JSON object's keys name: its file (``"cam.json"``), else the argument (``"camera"``)."""
    return argument if isinstance(source, Mapping) else str(source)


def camera_from_dict(data: str | os.PathLike[str] | Mapping[str, Any]) -> Camera:
    """A :class:`Camera` from a JSON object (or a path to one).

    Format: ``{"K": 3x3, "width": W, "height": H}`` plus exactly one pose:
    ``"cam_from_world": 4x4``, ``"world_from_cam": 4x4``, or ``"pose6": [x, y, z, a, b, c]`` of
    ``world_from_cam`` with ``"euler_axes"`` (default ``"xyz"``, SciPy naming) and ``"degrees"``
    (a JSON boolean, default false).

    Convention:
        OpenCV camera axes, pixel centres at integers, metres, radians unless ``"degrees": true``.

    Raises:
        InputError: naming the file (``camera`` for a mapping) and the key for a missing key or a value of the
        wrong type or shape.
    """
    d = read_json_object(data, "camera", "a camera JSON file")
    label = _source_label("camera", data)
    where = f"{label}:"
    poses = [key for key in CAMERA_POSE_KEYS if key in d]
    euler_keys = ("euler_axes", "degrees") if poses == ["pose6"] else ()
    check_known_keys(d, ("K", "width", "height", *CAMERA_POSE_KEYS, *euler_keys), where)
    missing = [key for key in ("K", "width", "height") if key not in d]
    if missing:
        raise fail(label, f"lacks {', '.join(missing)}", 'give "K" (3x3), "width" and "height" in pixels')
    if len(poses) != 1:
        raise fail(label, f"gives poses {poses or 'none'}", f"give exactly one of {', '.join(CAMERA_POSE_KEYS)}")
    K, pose = json_array(d, "K", label), json_array(d, poses[0], label)
    width, height = json_size(d, "width", label), json_size(d, "height", label)
    if poses[0] == "cam_from_world":
        return Camera(K, pose, width, height)
    if poses[0] == "world_from_cam":
        return Camera.from_world_from_cam(K, pose, width, height)
    axes, degrees = json_string(d, "euler_axes", label, "xyz"), json_boolean(d, "degrees", label, False)
    return Camera.from_pose6(K, pose, width, height, axes, degrees)


def end_effector_from_dict(data: str | os.PathLike[str] | Mapping[str, Any]) -> EndEffector:
    """An :class:`EndEffector` from a JSON object (or a path to one).

    Format: ``{"is_open": bool, "gripper_width_m": optional}`` plus either ``"matrix"``
    (4x4 ``world_from_ee``) or ``"position"`` with exactly one rotation: ``"quat"`` (with
    ``"quat_order"``, ``"xyzw"`` or ``"wxyz"``: required), ``"rotation"`` (3x3), ``"euler"`` (with ``"axes"``,
    ``"degrees"``) or ``"axis_angle"`` (radians). Booleans are JSON booleans (``"false"`` is rejected).

    Convention:
        World frame, metres; quaternion order explicit; SciPy Euler naming.

    Raises:
        InputError: naming the file (``ee`` for a mapping) and the key for a missing key or a value of the wrong
        type or shape.
    """
    d = read_json_object(data, "ee", "an end-effector JSON file")
    label = _source_label("ee", data)
    where = f"{label}:"
    rotations = [key for key in EE_ROTATION_KEYS if key in d]
    form_keys = {"matrix": (), "quat": ("position", "quat_order"), "euler": ("position", "axes", "degrees")}
    extra = form_keys.get(rotations[0], ("position",)) if len(rotations) == 1 else ("position",)
    check_known_keys(d, ("is_open", "gripper_width_m", *EE_ROTATION_KEYS, *extra), where)
    if "is_open" not in d:
        raise fail(label, 'lacks "is_open"', 'give "is_open": true (open) or false (closed)')
    is_open, width = json_boolean(d, "is_open", label, True), json_optional_number(d, "gripper_width_m", label)
    if len(rotations) != 1:
        raise fail(
            label, f"gives rotations {rotations or 'none'}", f"give exactly one of {', '.join(EE_ROTATION_KEYS)}"
        )
    kind = rotations[0]
    rotation = json_array(d, kind, label)
    if kind == "matrix":
        return EndEffector.from_matrix(rotation, is_open, width)
    if "position" not in d:
        raise fail(label, 'lacks "position"', 'give "position": [x, y, z] in metres (world frame)')
    position = json_array(d, "position", label)
    if kind == "quat":
        if "quat_order" not in d:
            raise fail(key_path(where, "quat_order"), "is missing (a quaternion is read in its stated order only)",
                       'add "quat_order": "xyzw" (ROS, SciPy, robosuite) or "wxyz" (MuJoCo)')  # fmt: skip
        return EndEffector(position, rotation, is_open, json_string(d, "quat_order", label, "xyzw"), width)
    if kind == "rotation":
        return EndEffector.from_rotation_matrix(position, rotation, is_open, width)
    if kind == "euler":
        axes, degrees = json_string(d, "axes", label, "xyz"), json_boolean(d, "degrees", label, False)
        return EndEffector.from_euler(position, rotation, is_open, axes, degrees, width)
    return EndEffector.from_axis_angle(position, rotation, is_open, width)


# --------------------------------------------------------------------------- images


def load_rgb(path: str | os.PathLike[str], argument: str = "rgb") -> np.ndarray:
    """An RGB image ``(H, W, 3)`` uint8 from an 8-bit image file (PNG, JPEG, ...; alpha dropped, gray expanded).

    Raises:
        InputError: naming ``argument`` when the file is missing, not an image, or a 16-bit/float image
        (a depth map given as the RGB image).
    """
    from PIL import Image

    expected = "an 8-bit RGB image (PNG or JPEG)"
    p = input_file(path, argument, expected)
    try:
        with Image.open(p) as image:
            mode = image.mode
            rgb = None if mode in ("I", "F") or mode.startswith("I;16") else np.asarray(image.convert("RGB"))
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as error:
        raise fail(argument, f"{p} is not a readable image ({error})", f"pass {expected}") from None
    if rgb is None:
        raise fail(argument, f"{p} is a {mode} image (16-bit or float, like a depth map)", f"pass {expected}")
    return rgb


def _native_depth(depth: Any, source: Path, argument: str) -> np.ndarray:
    """``depth`` checked to be a numeric array, in the machine's byte order (a big-endian ``>f4`` file
    reads the same values as a native one)."""
    if not isinstance(depth, np.ndarray):
        raise fail(argument, f"{source} holds a {type(depth).__name__}, not one array", "save one array with np.save")
    if depth.dtype.kind not in "fiu":
        raise fail(argument, f"{source} holds a {depth.dtype} array",
                   "save float metres or integer units (with --depth-scale)")  # fmt: skip
    if depth.ndim != 2 and not (depth.ndim == 3 and depth.shape[2] == 1):
        raise fail(argument, f"{source} holds an array of shape {depth.shape}", "save one (H, W) depth image")
    return depth if depth.dtype.isnative else depth.astype(depth.dtype.newbyteorder("="))


def _load_npy(p: Path, argument: str) -> np.ndarray:
    with p.open("rb") as file:
        magic = file.read(len(NPY_MAGIC))
    if magic != NPY_MAGIC:
        raise fail(argument, f"{p} is not a NumPy .npy file (no .npy header)", "save the depth with np.save")
    try:
        return np.load(p, allow_pickle=False)
    except ValueError as error:
        if "pickle" in str(error):
            raise fail(argument, f"{p} holds pickled Python objects, which aimbot never loads",
                       "save a numeric array (float metres or integer units) with np.save") from None  # fmt: skip
        raise fail(argument, f"{p} is not a readable .npy file ({error})", "save the depth with np.save") from None
    except (OSError, EOFError) as error:
        raise fail(argument, f"{p} is not a readable .npy file ({error})", "save the depth with np.save") from None


def load_depth(
    path: str | os.PathLike[str], depth_scale: float | None = None, argument: str = "depth"
) -> tuple[np.ndarray, float | None]:
    """A depth image and its scale from ``.npy`` (float metres, or integer with a scale) or 16-bit PNG.

    Byte order is normalised to native; pickled ``.npy`` files are never loaded.

    Returns:
        ``(depth (H, W), depth_scale)``: a 16-bit PNG needs ``depth_scale`` (metres per unit).

    Raises:
        InputError: naming ``argument`` (or ``depth_scale``) for a missing, unreadable, pickled or
        non-numeric file, an unknown extension, or integer depth without a scale.
    """
    expected = "a .npy (metres) or 16-bit .png depth file"
    p = input_file(path, argument, expected)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        depth = _load_npy(p, argument)
    elif suffix == ".png":
        from PIL import Image

        try:
            with Image.open(p) as image:
                depth = np.asarray(image)
        except (OSError, ValueError, SyntaxError, Image.DecompressionBombError) as error:
            raise fail(argument, f"{p} is not a readable PNG ({error})", f"pass {expected}") from None
        if depth.dtype.kind not in "iu" or depth.ndim != 2:
            raise fail(argument, f"{p} decodes to {depth.dtype} {depth.shape}", "save depth as a 16-bit PNG or a .npy")
    else:
        raise fail(argument, f"{p} has the extension {suffix or '(none)'!r}", f"pass {expected}")
    depth = _native_depth(depth, p, argument)
    if depth.dtype.kind in "iu" and depth_scale is None:
        raise fail(
            "depth_scale",
            f"is needed for integer depth in {p}",
            "pass --depth-scale in metres per unit (RealSense: 0.001)",
        )
    return depth, depth_scale


# --------------------------------------------------------------------------- outputs


def _limit(folder: Path, name: str, default: int) -> int:
    try:
        return int(os.pathconf(folder, name))
    except (OSError, ValueError):
        return default


def _existing_ancestor(path: Path) -> Path:
    """The nearest folder above ``path`` that exists (a too-long or unreachable component counts as absent)."""
    for ancestor in path.parents:
        try:
            if ancestor.exists():
                return ancestor
        except OSError:
            continue
    return Path(path.anchor or ".")


def writable_location(path: str | os.PathLike[str], argument: str) -> Path:
    """``path`` as an absolute :class:`~pathlib.Path` after checking a file or folder can be made there;
    creates nothing.

    Checked: no folder above it is a file; every name fits the filesystem's limit (and the whole path);
    the nearest existing folder is writable.

    Raises:
        InputError: naming ``argument``, the problem and the fix.
    """
    p = Path(path).absolute()
    ancestor = _existing_ancestor(p)
    if not ancestor.is_dir():
        raise fail(argument, f"{path} is under {ancestor}, which is a file, not a folder", "name a path in a folder")
    name_max = _limit(ancestor, "PC_NAME_MAX", DEFAULT_NAME_MAX)
    for part in p.relative_to(ancestor).parts:
        if len(os.fsencode(part)) > name_max:
            raise fail(argument, f"the name {part[:24]}... is {len(os.fsencode(part))} bytes long",
                       f"use names of at most {name_max} bytes (this filesystem's limit)")  # fmt: skip
    path_max = _limit(ancestor, "PC_PATH_MAX", DEFAULT_PATH_MAX)
    if len(os.fsencode(p)) >= path_max:
        raise fail(argument, f"the path is {len(os.fsencode(p))} bytes long", f"use a path under {path_max} bytes")
    if not os.access(ancestor, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise fail(argument, f"cannot write {path} (permission denied)", "name a path in a folder you can write")
    return p


def output_file(path: str | os.PathLike[str], argument: str = "out", suffixes: tuple[str, ...] = (".png",)) -> Path:
    """``path`` as an absolute :class:`~pathlib.Path` after checking it can be written; creates nothing.

    Checked: the extension is one of ``suffixes``; the path is not a directory; and
    :func:`writable_location` (no file above it, names within the filesystem's limits, writable).

    Raises:
        InputError: naming ``argument``, the problem and the fix.
    """
    p = Path(path).absolute()
    if p.suffix.lower() not in suffixes:
        wanted = " or ".join(suffixes)
        raise fail(argument, f"{path} has the extension {p.suffix or '(none)'!r}", f"name a {wanted} file")
    writable_location(p, argument)
    if p.is_dir():
        raise fail(argument, f"{path} is a directory", f"name a file in it, e.g. {Path(path) / ('out' + suffixes[0])}")
    if p.exists() and not p.is_file():
        raise fail(argument, f"{path} exists and is not a regular file", "name a new file")
    return p


def write_output(path: Path, write: Callable[[Path], None], argument: str = "out") -> Path:
    """Write ``path`` through ``write(temporary_path)`` and rename it into place.

    Missing folders are created first; when ``write`` fails (any exception, Ctrl-C included), the
    temporary file and the folders this call created are removed, so nothing half-written remains.

    Raises:
        InputError: naming ``argument`` when the filesystem refuses the write (any :class:`OSError`: disk full,
        file size limit, quota, read-only, permissions).
    """
    to_create: list[Path] = []
    folder = path.parent
    while not folder.exists():
        to_create.append(folder)
        folder = folder.parent
    created: list[Path] = []
    temporary = path.with_name(f".aimbot-{secrets.token_hex(4)}{path.suffix}")
    try:
        for folder in reversed(to_create):
            folder.mkdir()
            created.append(folder)
        write(temporary)
        os.replace(temporary, path)
    except BaseException as error:
        temporary.unlink(missing_ok=True)
        for folder in reversed(created):
            try:
                folder.rmdir()
            except OSError:
                pass
        if isinstance(error, OSError):  # any refusal: disk full, file size limit (EFBIG), quota, read-only, ...
            raise fail(argument, f"cannot write {path} ({error.strerror or type(error).__name__})",
                       OS_ERROR_FIX) from None  # fmt: skip
        raise
    return path


def save_png(path: str | os.PathLike[str], image: np.ndarray, argument: str = "out") -> Path:
    """Write an RGB ``(H, W, 3)`` uint8 image as PNG (checked by :func:`output_file`, written by
    :func:`write_output`: parent folders created, nothing left on failure); returns ``path`` as given."""
    from PIL import Image

    write_output(output_file(path, argument), lambda temporary: Image.fromarray(image).save(temporary, format="PNG"),
                 argument)  # fmt: skip
    return Path(path)
