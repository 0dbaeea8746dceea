"""Per-view cost from raw arrays on real simulator frames, beside the paper transcription (benchmarks/baseline.py).

What a user with raw arrays per frame pays: ``Camera(K, cam_from_world, W, H)``, ``EndEffector(position,
quat, is_open)`` and the cue, every view, for a fixed camera (agentview: shooting line) and a moving wrist
camera (robot0_eye_in_hand: reticle). Frames: robosuite Lift with a Panda at 256x256, recorded once at the
start (RGB, metric depth, K, cam_from_world, end-effector position and quaternion, gripper state), the arm
driven towards the cube and back with noise so rays hit the cube, the table and the gripper's own fingers.
Each output image is consumed (one pixel read) before the next view; both sides are timed the same way:
per frame the fastest of ``--repeats`` back-to-back calls, averaged over the frames (see bench_core.py).
Both start from the raw quaternion: the baseline converts it with the textbook formula in NumPy.
Two accountings: per view, everything built for each view (strict: the end-effector twice per frame), and
per frame, the end-effector built once for the frame's two views (what a robot loop does), halved.

    python benchmarks/bench_raw_arrays.py [--frames 200] [--size 256]

Target: aimbot >= 20x the baseline per view, construction included.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

TARGET = 20.0
CAMERAS = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}


def record(frames: int, size: int, seed: int = 0, surfaces: bool = False) -> list[dict]:
    """``frames`` robosuite Lift steps as raw arrays: per camera RGB, depth, K, cam_from_world; EE pose.

    With ``surfaces``, per camera also ``"surface"``: ``(H, W)`` int, the root body of the geom MuJoCo's
    segmentation render sees at each pixel (table, cube, robot; -1 for none), top-down like the images.
    """
    from aimbot.sim import camera_from_sim, ee_from_obs, make_env, metric_depth, model_and_data, sim_of
    from aimbot.sim.obs import resolve_orientation

    extra = {"camera_segmentations": "element"} if surfaces else {}
    env = make_env("Lift", tuple(CAMERAS), size, size, seed=seed, **extra)
    obs = env.reset()
    sim = sim_of(env)
    model, _ = model_and_data(sim)
    root_of_geom = np.append(np.asarray(model.body_rootid)[np.asarray(model.geom_bodyid)], -1)  # [-1] -> -1
    orientation = resolve_orientation(None)
    rng = np.random.default_rng(seed)
    out = []
    for step in range(frames):
        cube = np.asarray(obs["cube_pos"])
        ee = np.asarray(obs["robot0_eef_pos"])
        # Down to the cube and back up, gripper closing near it: rays hit the cube, table and fingers.
        phase = (step // 50) % 2
        target = cube + ([0, 0, 0.01] if phase == 0 else [0, 0, 0.25])
        action = np.zeros(7)
        action[:3] = np.clip(6.0 * (target - ee), -1, 1) + rng.normal(scale=0.2, size=3)
        action[6] = 1.0 if np.linalg.norm(target - ee) < 0.03 or phase == 1 else -1.0
        obs, *_ = env.step(action)
        end_effector = ee_from_obs(obs)
        frame = {
            "position": np.array(obs["robot0_eef_pos"], dtype=np.float64),
            "quat": np.array(obs["robot0_eef_quat"], dtype=np.float64),
            "is_open": bool(end_effector.is_open),
        }
        for name in CAMERAS:
            rgb = np.ascontiguousarray(orientation.to_top_down(obs[f"{name}_image"]))
            depth = np.ascontiguousarray(metric_depth(orientation.to_top_down(obs[f"{name}_depth"]), sim=sim))
            camera = camera_from_sim(sim, name, size, size)
            frame[name] = {"rgb": rgb, "depth": depth, "K": np.array(camera.K), "pose": np.array(camera.cam_from_world)}
            if surfaces:
                geoms = orientation.to_top_down(obs[f"{name}_segmentation_element"])[..., 0]
                frame[name]["surface"] = root_of_geom[np.where(geoms >= 0, geoms, -1)]
        out.append(frame)
    env.close()
    return out


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit xyzw quaternion (the textbook formula; the baseline's conversion)."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def per_view_seconds(fn, frames: list[dict], repeats: int) -> float:
    """Mean over frames of each frame's fastest of ``repeats`` back-to-back calls."""
    total = 0.0
    for frame in frames:
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            fn(frame)
            best = min(best, time.perf_counter() - start)
        total += best
    return total / len(frames)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    from aimbot.sim.gl import configure_headless_gl

    configure_headless_gl()
    import aimbot
    from baseline import render_on_fixed_camera, render_on_wrist_camera

    start = time.perf_counter()
    frames = record(args.frames, args.size)
    recorded_s = time.perf_counter() - start
    size = args.size

    def aimbot_view(name: str, draw):
        def run(f: dict) -> int:
            view = f[name]
            camera = aimbot.Camera(view["K"], view["pose"], size, size)
            ee = aimbot.EndEffector(f["position"], f["quat"], f["is_open"])
            return int(draw(view["rgb"], view["depth"], camera, ee)[0, 0, 0])

        return run

    def baseline_view(name: str, draw):
        def run(f: dict) -> int:
            view = f[name]
            rotation = rotation_from_quat(f["quat"])
            image = draw(view["rgb"], view["depth"], view["pose"], view["K"], f["position"], rotation, f["is_open"])
            return int(image[0, 0, 0])

        return run

    def baseline_frame(f: dict) -> int:
        rotation = rotation_from_quat(f["quat"])
        total = 0
        for name, kind in CAMERAS.items():
            view = f[name]
            draw = render_on_fixed_camera if kind == "fixed" else render_on_wrist_camera
            image = draw(view["rgb"], view["depth"], view["pose"], view["K"], f["position"], rotation, f["is_open"])
            total += int(image[0, 0, 0])
        return total

    def aimbot_frame(f: dict) -> int:
        ee = aimbot.EndEffector(f["position"], f["quat"], f["is_open"])
        total = 0
        for name, kind in CAMERAS.items():
            view = f[name]
            camera = aimbot.Camera(view["K"], view["pose"], size, size)
            draw = aimbot.shooting_line if kind == "fixed" else aimbot.reticle
            total += int(draw(view["rgb"], view["depth"], camera, ee)[0, 0, 0])
        return total

    cases = {
        "agentview (fixed)": (
            baseline_view("agentview", render_on_fixed_camera),
            aimbot_view("agentview", aimbot.shooting_line),
        ),
        "eye_in_hand (wrist)": (
            baseline_view("robot0_eye_in_hand", render_on_wrist_camera),
            aimbot_view("robot0_eye_in_hand", aimbot.reticle),
        ),
    }
    shown = [
        aimbot.trace(f[name]["depth"], aimbot.Camera(f[name]["K"], f[name]["pose"], size, size),
                     aimbot.EndEffector(f["position"], f["quat"], f["is_open"]), kind=kind)
        for f in frames for name, kind in CAMERAS.items()
    ]  # fmt: skip
    print(
        f"aimbot from raw arrays: robosuite Lift (Panda) {size}x{size}, {len(frames)} frames recorded in "
        f"{recorded_s:.0f} s; EE visible in {np.mean([t.start_visible for t in shown]):.0%} of views, "
        f"{np.mean([len(t.visible) for t in shown]):.0f} ray points marched on average; one core"
    )
    for label, (baseline, ours) in cases.items():
        for fn in (baseline, ours):
            fn(frames[0])  # warm-up (numba compilation, PIL import)
        baseline_s = per_view_seconds(baseline, frames, args.repeats)
        ours_s = per_view_seconds(ours, frames, args.repeats)
        ratio = baseline_s / ours_s
        verdict = "ok" if ratio >= TARGET else "BELOW TARGET"
        print(f"  per view, {label:20s} baseline (paper transcription): {baseline_s * 1e6:8.1f} us/view")
        print(
            f"  per view, {label:20s} aimbot, Camera + EndEffector + cue: {ours_s * 1e6:8.1f} us/view  "
            f"{ratio:6.1f}x faster (target >= {TARGET:.0f}x: {verdict})"
        )
    for fn in (baseline_frame, aimbot_frame):
        fn(frames[0])
    baseline_s = per_view_seconds(baseline_frame, frames, args.repeats) / len(CAMERAS)
    ours_s = per_view_seconds(aimbot_frame, frames, args.repeats) / len(CAMERAS)
    ratio = baseline_s / ours_s
    verdict = "ok" if ratio >= TARGET else "BELOW TARGET"
    print(f"  per frame, both views, halved: baseline {baseline_s * 1e6:8.1f} us/view, aimbot {ours_s * 1e6:8.1f} "
          f"us/view  {ratio:6.1f}x faster (target >= {TARGET:.0f}x: {verdict})")  # fmt: skip
    # Where the time goes, per view (the same frames, each part timed alone): the wrist view's objects, the
    # output image (a copy: the caller's image is never drawn on), and each cue given prebuilt objects
    # (copy included); what the cue adds to the copy is the march, the drawing and the checks around them.
    wrist = "robot0_eye_in_hand"
    for f in frames:
        f["prebuilt"] = {name: aimbot.Camera(f[name]["K"], f[name]["pose"], size, size) for name in CAMERAS} | {
            "ee": aimbot.EndEffector(f["position"], f["quat"], f["is_open"])
        }

    def prebuilt(name: str, draw):
        def run(f: dict) -> int:
            objects = f["prebuilt"]
            return int(draw(f[name]["rgb"], f[name]["depth"], objects[name], objects["ee"])[0, 0, 0])

        return run

    parts = {
        "Camera(K, cam_from_world, W, H)": lambda f: aimbot.Camera(f[wrist]["K"], f[wrist]["pose"], size, size),
        "EndEffector(position, quat, is_open)": lambda f: aimbot.EndEffector(f["position"], f["quat"], f["is_open"]),
        "rgb.copy() (the output image)": lambda f: f[wrist]["rgb"].copy(),
        "shooting_line, prebuilt objects": prebuilt("agentview", aimbot.shooting_line),
        "reticle, prebuilt objects": prebuilt(wrist, aimbot.reticle),
    }
    for label, fn in parts.items():
        fn(frames[0])
        print(f"    {label:38s}: {per_view_seconds(fn, frames, args.repeats) * 1e6:6.1f} us")


if __name__ == "__main__":
    main()
