"""The official AimBot LIBERO renderer's rules, transcribed for the tests (written to mirror openvla-mini's
experiments/robot/libero/reticle_builder.py, cited by line; no code of it is copied): what aimbot's
``TraceConfig(rules="official_libero")`` is held to."""

from __future__ import annotations

import numpy as np


def official_visible(depth, u, v, z):
    """``_check_visibility`` (L89-L110) of a point at aimbot pixel ``(u, v)``, camera-frame depth ``z``:
    robosuite's coordinate is aimbot's + 0.5, truncated by ``int()`` in ``_3d_to_2d`` (L84-L85); visible
    unless the 2x2 slice ending there (L103) is empty or holds a depth below ``z`` (L107)."""
    if z <= 0:
        return False
    col, row = int(u + 0.5), int(v + 0.5)
    if not (0 <= col < depth.shape[1] and 0 <= row < depth.shape[0]):
        return False
    region = depth[row - 1 : row + 1, col - 1 : col + 1]
    return region.size > 0 and not region.min() < z


def official_march(depth, camera, origin, direction, step, tolerance, limit):
    """``_find_stop_point`` (L112-L171): the visibility of each recorded sample, ``limit`` samples at most."""
    visibility: list[bool] = []
    for i in range(limit):
        uv, z = camera.project((origin + (i + 1) * step * direction)[None])
        visible = official_visible(depth, uv[0, 0], uv[0, 1], z[0])
        if tolerance == 0:
            if not visible:
                break
        else:
            if not visible and len(visibility) > 2 * tolerance:
                break
            if sum(1 for seen in visibility[: 2 * tolerance] if not seen) > tolerance:
                break
        visibility.append(visible)
    return np.array(visibility, dtype=bool)


def official_centre_sample(visible):
    """The wrist reticle's sample by ``render_on_wst_camera`` (L345-L352): the last sample of the first run of
    visible samples, or of the second when it is more than 8 samples longer; None when none is visible."""
    edges = np.flatnonzero(np.diff(np.r_[0, np.asarray(visible, dtype=int), 0]))
    runs = [(start, end - 1) for start, end in zip(edges[::2], edges[1::2], strict=True)]
    if not runs:
        return None
    if len(runs) > 1 and runs[1][1] - runs[1][0] > runs[0][1] - runs[0][0] + 8:
        return runs[1][1]
    return runs[0][1]
