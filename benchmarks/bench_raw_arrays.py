"""Per-view cost from raw arrays on real simulator frames, as a data stream, beside the paper transcription
(benchmarks/baseline.py) and the copy floor, all timed the same way in one process.

What a user with raw arrays per frame pays for one view's cue, for a fixed camera (agentview: shooting line) and a
moving wrist camera (robot0_eye_in_hand: reticle), two ways: ``aimbot.ViewDrawer(kind=..., quat_order="xyzw")``
bound once and ``drawer.draw(rgb, depth, K, cam_from_world, position, quat, is_open)`` per view (one compiled call:
the checks, the march and the drawing), and, as before it, ``Camera(K, cam_from_world, W, H)``,
``EndEffector(position, quat, is_open, "xyzw")`` and ``shooting_line`` / ``reticle`` per view ("objects + cue").
Frames: robosuite Lift with a Panda at 256x256, recorded once at the start (RGB, metric depth, K,
cam_from_world, end-effector position and quaternion, gripper state), the arm driven towards the cube and back
with noise so rays hit the cube, the table and the gripper's own fingers. Both sides start from the raw
quaternion: the baseline converts it with the textbook formula in NumPy.

The headline is the stream: ``--calls`` calls cycling over the ``--frames`` recorded frames, every view drawn
from that frame's own arrays, each output consumed (one pixel read) and freed before the next call, the median
over all calls; the cases of one view take turns in ``--rounds`` rounds, so a machine that gets busier or quieter
during the run moves them alike. Beside it, timed the same way: the paper transcription, and the copy
floor (``rgb.copy()``: the output image a new-image call must write). In place draws into a copy of the frame
made before the timer (the caller's own image). Then the repeat way of earlier reports (per frame the fastest of
``--repeats`` back-to-back calls on the same arrays, averaged over the frames: warm caches), and where the time
goes.

    python benchmarks/bench_raw_arrays.py [--frames 40] [--calls 4000] [--size 256] [--rounds 20]

Targets (issue 21): a new image within 2x of the copy floor, in place within 1x of it (about 13 and 7 us at
256x256 on idle cores); and >= 20x the baseline per view, construction included.

Last runs (2026-12-24, four rounds alternating the code before the disc run (c7fbd97, timing in blocks) with the
current code timed in blocks (``--rounds 1``) and in 20 rounds, load average 1.0-1.4; ranges): ViewDrawer, fixed
view: 5.6-6.2 us new image / 2.3-2.6 us in place against a copy floor of 3.2-3.5 us and a baseline of 160-188 us
(1.74-1.83x / 0.72-0.78x the floor in all three); wrist: 6.0-6.6 / 2.7-3.0 us against 3.1-3.5 and 159-185 us
(1.83-1.90x / 0.83-0.92x); 27-31x the baseline. Both targets met in every run, and in all of that day's others
(about 40, some beside a memory-streaming process or two busy loops: at most 1.95x, once 1.99x / 0.92x); the wrist
view's margin is thin: 3 of 11 runs earlier that day, the host busier, read 2.01-2.12x for a new image, and the
floor itself moves with where the copy's source and output lie (2.7-4.2 us for the same copy). On the slower,
busier host of 2026-12-23 (copy floor 7-11 us) a new image was within 2x of the floor in some runs only (README,
"Speed").
"""

from __future__ import annotations

import argparse
import gc
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

TARGET = 20.0
#: Stream targets as multiples of the copy floor: a new image, and drawing into the caller's image.
FLOOR_TARGETS = {"new image": 2.0, "in place": 1.0}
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
    """Mean over frames of each frame's fastest of ``repeats`` back-to-back calls (the repeat way)."""
    total = 0.0
    for frame in frames:
        best = float("inf")
        for _ in range(repeats):
            start = time.perf_counter()
            fn(frame)
            best = min(best, time.perf_counter() - start)
        total += best
    return total / len(frames)


def stream_seconds(fn, frames: list, calls: int) -> float:
    """Median of ``calls`` calls of ``fn(frame)``, cycling over ``frames`` (the stream way).

    ``fn`` consumes its output before it returns, and drops it: each call allocates and frees its own.
    The garbage collector is paused while timing (it would run inside some calls, and the same in all).
    """
    return stream_medians({"": (fn, calls)}, frames, rounds=1)[""]


def stream_medians(cases: dict, frames: list, rounds: int) -> dict:
    """Per case ``label: (fn, calls)``, the median of its ``calls`` calls of ``fn(frame)``, the cases taking
    turns: ``rounds`` rounds, in each every case makes its share of its calls (each case cycles over ``frames``
    on its own). So a machine that gets busier or quieter during the run moves every case alike, and a ratio
    of two cases compares calls made in the same seconds. Each turn starts with one untimed pass over the frames:
    the case before it evicted this case's arrays from the caches (the first copies of a 256x256 frame after the
    baseline's turn take up to half as long again), and without that pass the case after the baseline would pay
    for it, in every round.
    """
    times = {label: np.empty(calls) for label, (_, calls) in cases.items()}
    count = len(frames)
    gc.collect()
    gc.disable()
    try:
        for turn in range(rounds):
            for label, (fn, calls) in cases.items():
                out = times[label]
                for frame in frames:
                    fn(frame)
                for call in range(turn * calls // rounds, (turn + 1) * calls // rounds):
                    frame = frames[call % count]
                    start = time.perf_counter()
                    fn(frame)
                    out[call] = time.perf_counter() - start
    finally:
        gc.enable()
    return {label: float(np.median(out)) for label, out in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=40)
    parser.add_argument("--calls", type=int, default=4000, help="stream calls per case (the baseline: a tenth)")
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rounds", type=int, default=20, help="stream: rounds in which the cases take turns")
    args = parser.parse_args()
    from aimbot.sim.gl import configure_headless_gl

    configure_headless_gl()
    import aimbot
    from baseline import render_on_fixed_camera, render_on_wrist_camera

    start = time.perf_counter()
    frames = record(args.frames, args.size)
    recorded_s = time.perf_counter() - start
    size = args.size
    draws = {"fixed": aimbot.shooting_line, "wrist": aimbot.reticle}
    draws_inplace = {"fixed": aimbot.shooting_line_inplace, "wrist": aimbot.reticle_inplace}
    drawers = {kind: aimbot.ViewDrawer(kind=kind, quat_order="xyzw") for kind in ("fixed", "wrist")}
    baselines = {"fixed": render_on_fixed_camera, "wrist": render_on_wrist_camera}

    def aimbot_view(name: str, draw):
        def run(f: dict) -> int:
            view = f[name]
            camera = aimbot.Camera(view["K"], view["pose"], size, size)
            ee = aimbot.EndEffector(f["position"], f["quat"], f["is_open"], "xyzw")
            return int(draw(view["rgb"], view["depth"], camera, ee)[0, 0, 0])

        return run

    def aimbot_inplace(name: str, draw):
        def run(f: dict) -> int:
            view = f[name]
            camera = aimbot.Camera(view["K"], view["pose"], size, size)
            ee = aimbot.EndEffector(f["position"], f["quat"], f["is_open"], "xyzw")
            draw(view["scratch"], view["depth"], camera, ee)
            return int(view["scratch"][0, 0, 0])

        return run

    def drawer_view(name: str, drawer, inplace: bool = False):
        def run(f: dict) -> int:
            view = f[name]
            image = view["scratch"] if inplace else view["rgb"]
            out = drawer.draw(image, view["depth"], view["K"], view["pose"], f["position"], f["quat"], f["is_open"],
                              inplace=inplace)  # fmt: skip
            return int(out[0, 0, 0])

        return run

    def baseline_view(name: str, draw):
        def run(f: dict) -> int:
            view = f[name]
            rotation = rotation_from_quat(f["quat"])
            image = draw(view["rgb"], view["depth"], view["pose"], view["K"], f["position"], rotation, f["is_open"])
            return int(image[0, 0, 0])

        return run

    def copy_floor(name: str):
        def run(f: dict) -> int:
            return int(f[name]["rgb"].copy()[0, 0, 0])

        return run

    for f in frames:
        for name in CAMERAS:
            f[name]["scratch"] = f[name]["rgb"].copy()
    shown = [
        aimbot.trace(f[name]["depth"], aimbot.Camera(f[name]["K"], f[name]["pose"], size, size),
                     aimbot.EndEffector(f["position"], f["quat"], f["is_open"], "xyzw"), kind=kind)
        for f in frames for name, kind in CAMERAS.items()
    ]  # fmt: skip
    print(
        f"aimbot from raw arrays: robosuite Lift (Panda) {size}x{size}, {len(frames)} frames recorded in "
        f"{recorded_s:.0f} s; EE visible in {np.mean([t.start_visible for t in shown]):.0%} of views, "
        f"{np.mean([len(t.visible) for t in shown]):.0f} ray points marched on average; one core; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )
    print(
        f"  stream: median of {args.calls} calls cycling over the frames (baseline: {args.calls // 10}), the cases "
        f"of a view taking turns in {args.rounds} rounds"
    )
    for name, kind in CAMERAS.items():
        cases = {
            "baseline (paper transcription)": baseline_view(name, baselines[kind]),
            "copy floor (rgb.copy())": copy_floor(name),
            "ViewDrawer, new image": drawer_view(name, drawers[kind]),
            "ViewDrawer, in place": drawer_view(name, drawers[kind], inplace=True),
            "objects + cue, new image": aimbot_view(name, draws[kind]),
            "objects + cue, in place": aimbot_inplace(name, draws_inplace[kind]),
        }
        for fn in cases.values():
            fn(frames[0])  # warm-up (numba compilation, PIL import)
        calls = {label: args.calls // 10 if label.startswith("baseline") else args.calls for label in cases}
        seconds = stream_medians({label: (fn, calls[label]) for label, fn in cases.items()}, frames, args.rounds)
        baseline_s, floor_s = seconds["baseline (paper transcription)"], seconds["copy floor (rgb.copy())"]
        for label, value in seconds.items():
            line = f"    {name:18s} {kind:5s} {label:31s}: {value * 1e6:8.1f} us/view"
            if label.startswith(("ViewDrawer", "objects")):
                form = label.split(", ")[1]
                within = value / floor_s
                verdict = "ok" if within <= FLOOR_TARGETS[form] else "ABOVE TARGET"
                line += (
                    f"  {baseline_s / value:5.1f}x the baseline, {within:4.2f}x the copy floor "
                    f"(target <= {FLOOR_TARGETS[form]:.0f}x: {verdict})"
                )
            print(line)
    print(f"  repeat way: per frame the fastest of {args.repeats} back-to-back calls, averaged over the frames")
    for name, kind in CAMERAS.items():
        baseline_s = per_view_seconds(baseline_view(name, baselines[kind]), frames, args.repeats)
        floor_s = per_view_seconds(copy_floor(name), frames, args.repeats)
        print(f"    {name:18s} {kind:5s} baseline {baseline_s * 1e6:7.1f} us/view, copy floor {floor_s * 1e6:4.1f} us")
        for label, fn in (
            ("ViewDrawer", drawer_view(name, drawers[kind])),
            ("objects + cue", aimbot_view(name, draws[kind])),
        ):
            ours_s = per_view_seconds(fn, frames, args.repeats)
            ratio = baseline_s / ours_s
            verdict = "ok" if ratio >= TARGET else "BELOW TARGET"
            print(
                f"      {label} (new image) {ours_s * 1e6:6.1f} us/view  {ratio:5.1f}x faster "
                f"(target >= {TARGET:.0f}x: {verdict}), {ours_s / floor_s:4.2f}x the copy floor"
            )
    # Where the time goes, per view, in the stream way (each part timed alone on the same frames): the wrist
    # view's objects, the output image, and each cue given prebuilt objects (copy included); what the cue
    # adds to the copy is the march, the drawing and the checks around them.
    wrist = "robot0_eye_in_hand"
    for f in frames:
        f["prebuilt"] = {name: aimbot.Camera(f[name]["K"], f[name]["pose"], size, size) for name in CAMERAS} | {
            "ee": aimbot.EndEffector(f["position"], f["quat"], f["is_open"], "xyzw")
        }

    def prebuilt(name: str, draw):
        def run(f: dict) -> int:
            objects = f["prebuilt"]
            return int(draw(f[name]["rgb"], f[name]["depth"], objects[name], objects["ee"])[0, 0, 0])

        return run

    # The compiled call alone: the single-view kernel a new-image call runs, given its arguments as the
    # public function passes them (so the march, the drawing and numba's dispatch), into a scratch image;
    # and a compiled function of the same argument types that returns at once (numba's dispatch alone).
    import numba

    from aimbot.depth import kernel_depth
    from aimbot.render import LINE, RETICLE, _untraced_cue_frame
    from aimbot.settings import core_settings

    settings = core_settings(aimbot.DEFAULT_STYLE, (size, size))

    @numba.njit(nogil=True)
    def returns_at_once(*arguments):  # noqa: ARG001 - only its dispatch is timed
        return 0

    def kernel_arguments(f: dict, name: str, code: int) -> tuple:
        view, ee = f[name], f["prebuilt"]["ee"]
        camera = f["prebuilt"][name]
        depth, scale = kernel_depth(view["depth"], None)
        return (code, view["scratch"], depth, scale, camera.K, camera.cam_from_world, ee.position, ee.quat,
                False, settings.record, ee.is_open, False, settings.max_steps)  # fmt: skip

    from aimbot.stream import _stream_view

    def stream_arguments(f: dict, name: str, code: int) -> tuple:
        view = f[name]
        return (code, view["scratch"], view["depth"], view["K"], view["pose"], f["position"], f["quat"], False,
                settings.record, f["is_open"], settings.max_steps)  # fmt: skip

    for f in frames:
        f["kernel"] = {"agentview": kernel_arguments(f, "agentview", LINE), wrist: kernel_arguments(f, wrist, RETICLE)}
        f["stream"] = {"agentview": stream_arguments(f, "agentview", LINE), wrist: stream_arguments(f, wrist, RETICLE)}
    parts = {
        "Camera(K, cam_from_world, W, H)": lambda f: aimbot.Camera(f[wrist]["K"], f[wrist]["pose"], size, size),
        "EndEffector(position, quat, is_open, order)": lambda f: aimbot.EndEffector(
            f["position"], f["quat"], f["is_open"], "xyzw"
        ),
        "shooting_line, prebuilt objects": prebuilt("agentview", aimbot.shooting_line),
        "reticle, prebuilt objects": prebuilt(wrist, aimbot.reticle),
        "shooting_line kernel alone": lambda f: _untraced_cue_frame(*f["kernel"]["agentview"]),
        "reticle kernel alone": lambda f: _untraced_cue_frame(*f["kernel"][wrist]),
        "dispatch alone (same argument types)": lambda f: returns_at_once(*f["kernel"]["agentview"]),
        "ViewDrawer's kernel alone, line": lambda f: _stream_view(*f["stream"]["agentview"]),
        "ViewDrawer's kernel alone, reticle": lambda f: _stream_view(*f["stream"][wrist]),
        "its dispatch alone (same argument types)": lambda f: returns_at_once(*f["stream"]["agentview"]),
    }
    print("  parts (stream way):")
    part_s = {}
    for label, fn in parts.items():
        fn(frames[0])
        part_s[label] = stream_seconds(fn, frames, args.calls)
        print(f"    {label:38s}: {part_s[label] * 1e6:6.1f} us")
    floor_s = stream_seconds(copy_floor("agentview"), frames, args.calls)
    for cue in ("shooting_line", "reticle"):
        python_s = part_s[f"{cue}, prebuilt objects"] - part_s[f"{cue} kernel alone"] - floor_s
        print(f"    {cue}: Python around the kernel (prebuilt - kernel alone - copy floor): {python_s * 1e6:5.1f} us")
    for name, kind in CAMERAS.items():
        cue = "line" if kind == "fixed" else "reticle"
        inplace_s = stream_seconds(drawer_view(name, drawers[kind], inplace=True), frames, args.calls)
        python_s = inplace_s - part_s[f"ViewDrawer's kernel alone, {cue}"]
        print(
            f"    ViewDrawer.draw, {cue}: Python around its kernel (in place - kernel alone): {python_s * 1e6:4.1f} us"
        )


if __name__ == "__main__":
    main()
