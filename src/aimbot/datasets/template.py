"""A spec template from a dataset's features: ``aimbot inspect DATASET --write-spec spec.toml``.

The template guesses what a dataset's names and shapes tell (cameras, their depth, ``K`` and pose
columns, the end-effector and gripper keys of robomimic/LIBERO and LeRobot layouts) and writes
``"TODO: ..."`` where only a person can know (a quaternion order, an integer depth unit, an image
layout nothing records, a gripper rule). :func:`aimbot.datasets.spec.parse_spec` refuses any value
still starting with ``TODO``, so a template is never used with a silent default; each guess carries a
``# guessed`` comment to check.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from aimbot.datasets.episode import RAW_SUFFIX, FeatureInfo

#: What a template writes where a person must decide; :func:`aimbot.datasets.spec.parse_spec` rejects it.
TODO = "TODO"
_CAMERA_AFFIXES = re.compile(r"^(obs/|observation\.images\.|observation\.image\.|observation\.)|(_image|_rgb|_img)$")


def _camera_name(rgb_key: str) -> str:
    """``obs/agentview_image`` -> ``agentview``; ``observation.images.wrist`` -> ``wrist``."""
    name = _CAMERA_AFFIXES.sub("", rgb_key)
    name = _CAMERA_AFFIXES.sub("", name)
    return re.sub(r"[^A-Za-z0-9_]", "_", name) or "camera"


def _stem(rgb_key: str) -> str:
    """The key without its image suffix, what its depth, K and pose columns share: ``obs/agentview``."""
    return re.sub(r"(_image|_rgb|_img)$", "", rgb_key)


def _find(
    features: Mapping[str, FeatureInfo], candidates: list[str], shapes: tuple[tuple[int, ...], ...]
) -> str | None:
    for key in candidates:
        if key in features and tuple(features[key].shape) in shapes:
            return key
    return None


def _toml(value: Any) -> str:
    return json.dumps(value)


def spec_template(features: Mapping[str, FeatureInfo], metadata: Mapping[str, Any]) -> tuple[str, int]:
    """The TOML text of a spec template for a dataset with ``features`` and ``metadata``, and how many
    values in it a person must fill in (``TODO``).

    Convention:
        Guesses only from names and shapes: an RGB column is ``(H, W, 3)`` uint8 (its ``_raw`` copy
        skipped); its depth is a depth feature of the same ``H, W`` named like it (``<stem>_depth``,
        ``<key>_depth``); ``K`` a ``(3, 3)`` column ``<stem>_K``; the pose ``<stem>_cam_from_world`` /
        ``_world_from_cam`` / ``_ee_from_cam`` ``(4, 4)``; a camera whose name holds ``wrist`` or
        ``eye_in_hand`` is a wrist camera. robosuite's ``robot0_eef_pos`` / ``robot0_eef_quat`` are the
        end-effector (xyzw, robosuite's order) and its last action dimension the gripper command (-1 open).
        Float depth is metres; integer depth has no unit it could guess. The image layout is the one the
        metadata records (:func:`aimbot.datasets.spec.recorded_layout`), else a TODO.
    """
    from aimbot.datasets.spec import layout_orientation, recorded_layout
    from aimbot.sim.obs import WRIST_CAMERA_MARKERS

    todos = 0

    def todo(what: str) -> str:
        nonlocal todos
        todos += 1
        return _toml(f"{TODO}: {what}")

    lines = [
        "# AimBot spec template written by `aimbot inspect --write-spec` from the dataset's features.",
        '# Fill in every "TODO: ..." value (aimbot inspect / augment refuse the spec until then) and check',
        "# every value marked `# guessed`. Reference: docs/datasets-formats.md (the spec).",
        "",
    ]
    from aimbot.datasets.job import columns_with_cues

    drawn = set(columns_with_cues(metadata))
    image_keys = [
        key
        for key, feature in features.items()
        if feature.kind in ("image", "video")
        and len(feature.shape) == 3
        and feature.shape[2] == 3
        and feature.dtype == "uint8"
        and not (key.endswith(RAW_SUFFIX) and key[: -len(RAW_SUFFIX)] in features)
    ]
    if not image_keys:
        lines += ["[cameras.camera]", f"rgb = {todo('the (H, W, 3) uint8 RGB column (none found)')}"]
    for image_key in image_keys:
        # an augment output's columns with cues: their unaugmented copies, if kept, are the camera's RGB
        rgb_key = image_key + RAW_SUFFIX if image_key in drawn and image_key + RAW_SUFFIX in features else image_key
        name, stem, size = _camera_name(image_key), _stem(image_key), tuple(features[image_key].shape[:2])
        lines += [f"[cameras.{name}]", f"rgb = {_toml(rgb_key)}"]
        if rgb_key in drawn:
            lines.append(f"# {rgb_key!r} already carries AimBot cues (no unaugmented copy): augment the original")
        depth_candidates = [f"{stem}_depth", f"{image_key}_depth", f"{stem}.depth", f"{stem}_depth_image"]
        depth = _find(features, depth_candidates, (size, (*size, 1)))
        if depth is None:
            lines.append(f"depth = {todo(f'the depth column aligned to {image_key!r} (none found), or plane:z=...')}")
        else:
            lines.append(f"depth = {_toml(depth)}")
            if np.dtype(features[depth].dtype).kind in "ui":
                lines.append(f"depth_unit = {todo(f'{features[depth].dtype} depth: m, mm, 100um, ... per count')}")
            else:
                lines.append('depth_unit = "m"                     # float depth: metres (guessed)')
        wrist = any(marker in name for marker in WRIST_CAMERA_MARKERS)
        lines.append(f'kind = "{"wrist" if wrist else "fixed"}"   # guessed from the name')
        recorded = recorded_layout(metadata, rgb_key)
        if recorded is not None:
            lines.append(f'orientation = "{layout_orientation(recorded[0])}"   # recorded in {recorded[1]}')
        else:
            lines.append(
                f"orientation = {todo('none, flip_vertical, flip_horizontal or rotate_180 (stored vs upright)')}"
            )
        K = _find(features, [f"{stem}_K", f"{stem}.K", f"{stem}_intrinsics"], ((3, 3), (9,)))
        wanted = "3x3 intrinsics: [[...]], a column or file:cell.json#cameras.<name>.intrinsics"
        lines.append(f"K = {_toml(K) if K is not None else todo(wanted)}")
        for pose in ("cam_from_world", "world_from_cam", "ee_from_cam"):
            found = _find(features, [f"{stem}_{pose}", f"{stem}.{pose}"], ((4, 4), (16,)))
            if found is not None:
                lines.append(f"{pose} = {_toml(found)}")
                break
        else:
            what = "ee_from_cam (hand-eye)" if wrist else "cam_from_world (or world_from_cam)"
            lines.append(
                f"{'ee_from_cam' if wrist else 'cam_from_world'} = {todo(f'{what}: 4x4, a column or file:...')}"
            )
        lines.append("")
    lines.append("[end_effector]")
    position = _find(features, ["obs/robot0_eef_pos", "robot0_eef_pos", "observation.ee_pos"], ((3,),))
    quat = _find(features, ["obs/robot0_eef_quat", "robot0_eef_quat"], ((4,),))
    ee_pose = _find(features, ["obs/ee_pose", "observation.ee_pose"], ((4, 4), (16,)))
    if ee_pose is not None and position is None:
        lines.append(f"pose = {_toml(ee_pose)}")
    else:
        state = [key for key, f in features.items() if f.kind == "numeric" and len(f.shape) == 1]
        hint = f" (numeric columns: {', '.join(state[:6])})" if state else ""
        wanted = "(T, 3) EE position in metres, e.g. state[0:3]" + hint
        lines.append(f"position = {_toml(position) if position else todo(wanted)}")
        lines.append(f"rotation = {_toml(quat) if quat else todo('EE rotation column, e.g. state[3:7]')}")
        if quat is not None:
            lines.append('rotation_convention = "quat_xyzw"   # guessed: robosuite stores robot0_eef_quat as xyzw')
        else:
            lines.append(f"rotation_convention = {todo('quat_xyzw, quat_wxyz, axis_angle, matrix or euler_<axes>')}")
    lines += ["", "[gripper]"]
    actions = features.get("actions")
    if position is not None and actions is not None and len(actions.shape) == 1:
        lines += ['key = "actions[-1]"                  # guessed: robosuite/LIBERO gripper command, -1 open',
                  'open_when = "below"', "threshold = 0.0"]  # fmt: skip
    else:
        lines += [f"key = {todo('the value(s) deciding open/closed, e.g. actions[-1] or a finger joint')}",
                  f"open_when = {todo('above or below (the threshold means open)')}",
                  f"threshold = {todo('the number between open and closed')}"]  # fmt: skip
    return "\n".join(lines) + "\n", todos
