"""A straightforward per-point Python transcription of the paper's Appendix A.1 (the speed baseline).

Wld2Img, CheckVisibility, FindStopPoint, RenderOnFixedCamera and RenderOnWristCamera, one ray point
at a time with NumPy, drawing with PIL. It uses aimbot's pixel convention (centres at integers, so a
point's pixel is ``floor(u + 0.5)`` where the paper, with centres at +0.5, writes ``floor(u)``) and
aimbot's defaults, so its ray points and visibility are comparable to ``aimbot.trace`` one for one.
"""

from __future__ import annotations

import math

import numpy as np
from PIL import Image, ImageDraw


def wld2img(p_wld, cam_from_world, K):
    R = cam_from_world[0:3, 0:3]
    T = cam_from_world[0:3, 3]
    x_c, y_c, z_c = R @ p_wld + T
    if z_c <= 0:
        return None, None, z_c
    u_c = K[0, 0] * x_c / z_c + K[0, 1] * y_c / z_c + K[0, 2]
    v_c = K[1, 1] * y_c / z_c + K[1, 2]
    return u_c, v_c, z_c


def check_visibility(u, v, z, depth, height, width, epsilon):
    if z <= 0:
        return False
    if not (-0.5 <= u < width - 0.5) or not (-0.5 <= v < height - 0.5):
        return False
    observed = depth[math.floor(v + 0.5), math.floor(u + 0.5)]
    if not (observed > 0 and np.isfinite(observed)):
        return True  # holes pass, aimbot's default policy
    return not (observed <= z + epsilon)


def find_stop_point(p, rotation, cam_from_world, K, depth, height, width, step, tolerance, epsilon, max_distance=2.0):
    d = rotation[:, 2]
    points3d, points2d, visibility = [], [], []
    n = 0
    i = 0
    while (i + 1) * step <= max_distance + 1e-9:
        i += 1
        q = p + i * step * d
        u, v, z = wld2img(q, cam_from_world, K)
        vis = check_visibility(u, v, z, depth, height, width, epsilon)
        if n < tolerance and not vis:
            n += 1
        elif n >= tolerance:
            break
        points3d.append(q)
        points2d.append((u, v))
        visibility.append(vis)
    return points3d, points2d, visibility


def _spans(points2d, visibility, start):
    spans, current = [], [start]
    for uv, vis in zip(points2d, visibility, strict=True):
        if vis:
            current.append(uv)
        elif current:
            spans.append(current)
            current = []
    if current:
        spans.append(current)
    return spans


def render_on_fixed_camera(
    rgb,
    depth,
    cam_from_world,
    K,
    position,
    rotation,
    is_open,
    step=0.005,
    tolerance=10,
    epsilon=0.005,
    slack=0.05,  # aimbot's ee_occlusion_slack_m
    width_px=2.0,
    dot_radius=3.5,
):
    height, width = depth.shape
    u, v, z = wld2img(position, cam_from_world, K)
    if not check_visibility(u, v, z, depth, height, width, -slack):
        return rgb.copy()
    _, points2d, visibility = find_stop_point(
        position, rotation, cam_from_world, K, depth, height, width, step, tolerance, epsilon
    )
    image = Image.fromarray(rgb)
    draw = ImageDraw.Draw(image)
    spans = _spans(points2d, visibility, (u, v))
    chosen = [max(spans, key=len)] if is_open else spans
    for span in chosen:
        draw.line([span[0], span[-1]], fill=(0, 230, 64) if is_open else (160, 32, 240), width=round(width_px))
    color = (255, 0, 0) if is_open else (0, 64, 255)
    draw.ellipse([u - dot_radius, v - dot_radius, u + dot_radius, v + dot_radius], fill=color)
    return np.asarray(image)


def render_on_wrist_camera(
    rgb,
    depth,
    cam_from_world,
    K,
    position,
    rotation,
    is_open,
    step=0.005,
    tolerance=10,
    epsilon=0.005,
    slack=0.06,  # aimbot's wrist_ee_occlusion_slack_m
    max_distance=0.4,
    min_length=8.0,
    max_length=30.0,
    width_px=2.0,
    center_radius=3.0,
):
    height, width = depth.shape
    u, v, z = wld2img(position, cam_from_world, K)
    if not check_visibility(u, v, z, depth, height, width, -slack):
        return rgb.copy()
    _, points2d, visibility = find_stop_point(
        position, rotation, cam_from_world, K, depth, height, width, step, tolerance, epsilon
    )
    center, distance = (u, v), 0.0  # no visible point: the stop point is the end-effector itself
    for i in range(len(visibility) - 1, -1, -1):
        if visibility[i]:
            center, distance = points2d[i], (i + 1) * step
            break
    scaling = max((max_distance - distance) / max_distance, 0)
    length = min_length + scaling * (max_length - min_length)
    image = Image.fromarray(rgb)
    draw = ImageDraw.Draw(image)
    cu, cv = center
    draw.line([(cu - length, cv), (cu + length, cv)], fill=(0, 230, 64), width=round(width_px))
    draw.line([(cu, cv - length), (cu, cv + length)], fill=(0, 230, 64), width=round(width_px))
    color = (255, 0, 0) if is_open else (0, 64, 255)
    draw.ellipse([cu - center_radius, cv - center_radius, cu + center_radius, cv + center_radius], fill=color)
    return np.asarray(image)
