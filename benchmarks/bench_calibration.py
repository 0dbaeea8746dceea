"""How far the cue moves under calibration error, depth error and the depth-free plane fallback, on sim frames.

Frames: robosuite Lift with a Panda at 256x256 (bench_raw_arrays.record: the arm driven to the cube and back
with noise), agentview (fixed camera: shooting line) and robot0_eye_in_hand (wrist camera: reticle), with
MuJoCo's segmentation render mapped to root bodies (table, cube, robot). Each perturbation is compared with
the cue on the true camera and depth of the same frame:

* extrinsics: ``D @ cam_from_world`` with translation 0-3 cm and rotation 0-3 degrees in random directions
  (seeded; the same error for every frame of a trial, as a miscalibrated camera would have). On the wrist
  camera this is a hand-eye (``ee_from_cam``) error;
* depth: Gaussian noise, holes (random pixels set to NaN, the project's hole value; ``holes="pass"``), bias;
* depth-free: the table plane z = 0.8 m instead of the depth image (aimbot.depth_free).

Reported per case and camera: the start point's (EE dot) pixel shift, the stop point's (line end / reticle
centre) pixel shift, median and 90th percentile; how often the stop point lands on another surface (the
segmentation's root body at the stop pixel differs), how often it moves more than 5 cm along the ray, and how
often the cue appears or vanishes (a stop on one side only). Then agentview errors of 1-3 cm and 1-3 degrees
corrected by aimbot.calibration_refine.refine_extrinsics: the residual and the gripper's pixel error before and
after. A printed table and a JSON file.

    python benchmarks/bench_calibration.py [--frames 60] [--size 256] [--trials 8] [--json out/bench_calibration.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

CAMERAS = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}
TABLE_HEIGHT_M = 0.8  # robosuite Lift's table_offset z: the table top
ALONG_RAY_M = 0.05


def cue(trace) -> dict:
    """Start pixel, stop pixel and stop distance of a trace (NaN where undefined)."""
    nan2 = np.full(2, np.nan)
    start = trace.start_uv if trace.start_uv is not None and trace.start_visible else nan2
    stop = trace.stop_uv if trace.stop_uv is not None else nan2
    distance = np.nan if trace.distance_m is None else trace.distance_m
    return {"start": np.asarray(start, float), "stop": np.asarray(stop, float), "distance": distance}


def surface_at(surface: np.ndarray, uv: np.ndarray) -> int:
    """Root body id at pixel ``uv`` (-2 outside the image or undefined)."""
    if not np.all(np.isfinite(uv)):
        return -2
    column, row = (int(np.floor(c + 0.5)) for c in uv)
    height, width = surface.shape
    return int(surface[row, column]) if 0 <= row < height and 0 <= column < width else -2


def compare(reference: list[dict], perturbed: list[dict], surfaces: list[np.ndarray]) -> dict:
    """Statistics of perturbed cues against the reference cues of the same frames."""
    start_shift, stop_shift, other_surface, along, flips, both = [], [], 0, 0, 0, 0
    for ref, new, surface in zip(reference, perturbed, surfaces, strict=True):
        if np.all(np.isfinite(ref["start"])) and np.all(np.isfinite(new["start"])):
            start_shift.append(float(np.linalg.norm(ref["start"] - new["start"])))
        has_ref, has_new = np.all(np.isfinite(ref["stop"])), np.all(np.isfinite(new["stop"]))
        if has_ref != has_new:
            flips += 1
        if has_ref and has_new:
            both += 1
            stop_shift.append(float(np.linalg.norm(ref["stop"] - new["stop"])))
            other_surface += surface_at(surface, ref["stop"]) != surface_at(surface, new["stop"])
            along += abs(ref["distance"] - new["distance"]) > ALONG_RAY_M

    def quantiles(values: list[float]) -> tuple[float, float]:
        return (float(np.median(values)), float(np.percentile(values, 90))) if values else (np.nan, np.nan)

    return {
        "start_px_median_p90": quantiles(start_shift),
        "stop_px_median_p90": quantiles(stop_shift),
        "other_surface_rate": other_surface / both if both else np.nan,
        "stop_moves_5cm_rate": along / both if both else np.nan,
        "cue_appears_or_vanishes_rate": flips / len(reference),
        "compared": len(reference),
    }


REFINE_TARGETS = ((-0.1, -0.2, 0.95), (0.1, 0.2, 0.9), (0.1, -0.2, 1.05), (0.0, 0.0, 0.88))


def refinement(size: int, seed: int, trials: int) -> list[dict]:
    """Inject extrinsic errors into agentview and correct them with refine_extrinsics from four frames of
    the gripper driven over the table (the robot's visual meshes as the known surface)."""
    import aimbot
    from aimbot.calibration_refine import (
        extrinsic_difference,
        miscalibrated,
        random_extrinsic_error,
        refine_extrinsics,
    )
    from aimbot.sim import camera_from_sim, ee_from_obs, make_env, metric_depth, sim_of
    from aimbot.sim.body_points import body_surface_points
    from aimbot.sim.obs import resolve_orientation

    env = make_env("Lift", ("agentview",), size, size, seed=seed)
    obs = env.reset()
    sim = sim_of(env)
    orientation = resolve_orientation(None)
    depths, bodies, grips = [], [], []
    for target in REFINE_TARGETS:
        for _ in range(20):
            action = np.zeros(7)
            action[:3] = np.clip(8.0 * (np.asarray(target) - obs["robot0_eef_pos"]), -1, 1)
            obs, *_ = env.step(action)
        depths.append(metric_depth(orientation.to_top_down(obs["agentview_depth"]), sim=sim))
        bodies.append(body_surface_points(sim))
        grips.append(ee_from_obs(obs).position)
    camera = camera_from_sim(sim, "agentview", size, size)
    env.close()
    rng = np.random.default_rng(seed)
    rows = []
    for translation_m, rotation_deg in ((0.01, 1.0), (0.02, 2.0), (0.03, 3.0)):
        for _ in range(trials):
            wrong = miscalibrated(camera, random_extrinsic_error(translation_m, rotation_deg, rng))
            start = time.perf_counter()
            result = refine_extrinsics(wrong, depths, bodies)
            seconds = time.perf_counter() - start
            distance, angle = extrinsic_difference(result.camera, camera)

            def worst(cam: aimbot.Camera) -> float:
                return max(float(np.linalg.norm(cam.project(p)[0] - camera.project(p)[0])) for p in grips)

            rows.append({
                "injected_cm_deg": (translation_m * 100, rotation_deg),
                "residual_cm_deg": (distance * 100, angle),
                "ee_px_before_after": (worst(wrong), worst(result.camera)),
                "rms_mm": result.rms_m * 1000,
                "seconds": seconds,
            })  # fmt: skip
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--trials", type=int, default=8, help="random error directions per extrinsic level")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, default=Path("out/bench_calibration.json"))
    args = parser.parse_args()
    from aimbot.sim.gl import configure_headless_gl

    configure_headless_gl()
    import aimbot
    from aimbot.calibration_refine import extrinsic_error, random_extrinsic_error
    from aimbot.depth_free import Plane, plane_depth
    from bench_raw_arrays import record

    start = time.perf_counter()
    frames = record(args.frames, args.size, args.seed, surfaces=True)
    recorded_s = time.perf_counter() - start
    size = args.size
    rng = np.random.default_rng(args.seed)

    def traces(name: str, kind: str, camera_of, depth_of) -> list[dict]:
        out = []
        for index, f in enumerate(frames):
            ee = aimbot.EndEffector(f["position"], f["quat"], f["is_open"], "xyzw")
            out.append(cue(aimbot.trace(depth_of(index, f[name]), camera_of(f[name]), ee, kind=kind)))
        return out

    def true_camera(view: dict) -> aimbot.Camera:
        return aimbot.Camera(view["K"], view["pose"], size, size)

    def true_depth(index: int, view: dict) -> np.ndarray:
        return view["depth"]

    cases: dict[str, list[tuple]] = {}  # label -> [(camera_of, depth_of)] (several trials)
    levels = [(t, 0.0) for t in (0.0, 0.005, 0.01, 0.02, 0.03)] + [(0.0, r) for r in (0.5, 1.0, 2.0, 3.0)]
    for translation_m, rotation_deg in [*levels, (0.02, 2.0)]:
        label = f"extrinsics {translation_m * 100:.1f} cm, {rotation_deg:.1f} deg"
        trials = []
        for _ in range(1 if translation_m == rotation_deg == 0 else args.trials):
            error = (
                extrinsic_error(np.zeros(3), np.zeros(3))
                if translation_m == rotation_deg == 0
                else random_extrinsic_error(translation_m, rotation_deg, rng)
            )
            trials.append((lambda view, e=error: aimbot.Camera(view["K"], e @ view["pose"], size, size), true_depth))
        cases[label] = trials

    def noisy(std_m: float, seed: int):
        def depth_of(index: int, view: dict) -> np.ndarray:
            noise = np.random.default_rng([seed, index]).normal(scale=std_m, size=view["depth"].shape)
            return (view["depth"] + noise).astype(np.float32)

        return depth_of

    def holed(fraction: float, seed: int):
        def depth_of(index: int, view: dict) -> np.ndarray:
            depth = view["depth"].copy()
            depth[np.random.default_rng([seed, index]).random(depth.shape) < fraction] = np.nan
            return depth

        return depth_of

    def biased(bias_m: float):
        return lambda index, view: (view["depth"] + np.float32(bias_m)).astype(np.float32)

    for std in (0.002, 0.005, 0.01, 0.02):
        cases[f"depth noise sigma {std * 100:.1f} cm"] = [(true_camera, noisy(std, 1))]
    for fraction in (0.05, 0.2, 0.5):
        cases[f"depth holes {fraction:.0%} of pixels (NaN)"] = [(true_camera, holed(fraction, 2))]
    for bias in (-0.02, -0.01, 0.01, 0.02):
        cases[f"depth bias {bias * 100:+.0f} cm"] = [(true_camera, biased(bias))]
    table = Plane.horizontal(TABLE_HEIGHT_M)
    on_plane = lambda index, view: plane_depth(true_camera(view), table)  # noqa: E731
    cases["no depth: table plane z = 0.8 m"] = [(true_camera, on_plane)]

    results: dict[str, dict] = {}
    timing = time.perf_counter()
    for name, kind in CAMERAS.items():
        reference = traces(name, kind, true_camera, true_depth)
        surfaces = [f[name]["surface"] for f in frames]
        results[name] = {}
        for label, trials in cases.items():
            reference_all, perturbed_all, surfaces_all = [], [], []
            for camera_of, depth_of in trials:
                reference_all += reference
                perturbed_all += traces(name, kind, camera_of, depth_of)
                surfaces_all += surfaces
            results[name][label] = compare(reference_all, perturbed_all, surfaces_all)
    traced_s = time.perf_counter() - timing
    shown = [t for t in traces("agentview", "fixed", true_camera, true_depth)]
    print(
        f"cue displacement under calibration and depth error: robosuite Lift (Panda) {size}x{size}, "
        f"{len(frames)} frames recorded in {recorded_s:.0f} s (traced in {traced_s:.0f} s), {args.trials} "
        f"random directions per extrinsic level; agentview EE visible in "
        f"{np.mean([np.all(np.isfinite(t['start'])) for t in shown]):.0%} of frames"
    )
    header = (
        f"  {'case':38s} {'start px med/p90':>17s} {'stop px med/p90':>17s} {'other surface':>13s} "
        f"{'stop >5cm':>9s} {'cue flips':>9s}"
    )
    for name, kind in CAMERAS.items():
        print(f" {name} ({'shooting line' if kind == 'fixed' else 'reticle'})")
        print(header)
        for label, row in results[name].items():
            s_med, s_p90 = row["start_px_median_p90"]
            e_med, e_p90 = row["stop_px_median_p90"]
            print(
                f"  {label:38s} {s_med:8.2f}/{s_p90:8.2f} {e_med:8.2f}/{e_p90:8.2f} "
                f"{row['other_surface_rate']:13.0%} {row['stop_moves_5cm_rate']:9.0%} "
                f"{row['cue_appears_or_vanishes_rate']:9.0%}"
            )
    refined = refinement(size, args.seed, max(1, args.trials // 2))
    print(" agentview extrinsics corrected by refine_extrinsics (4 frames of the gripper over the table)")
    print(f"  {'injected':>14s} {'residual':>16s} {'EE px error before -> after':>28s} {'rms':>8s} {'time':>6s}")
    for row in refined:
        (t, r), (rt, rr), (before, after) = row["injected_cm_deg"], row["residual_cm_deg"], row["ee_px_before_after"]
        print(
            f"  {t:4.1f} cm {r:3.1f} deg {rt:6.2f} cm {rr:5.2f} deg {before:13.1f} -> {after:5.2f} px "
            f"{row['rms_mm']:5.1f} mm {row['seconds']:5.1f} s"
        )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "scene": f"robosuite Lift Panda {size}x{size}",
        "frames": len(frames),
        "trials": args.trials,
        "seed": args.seed,
        "cameras": results,
        "refinement": refined,
    }
    args.json.write_text(json.dumps(payload, indent=1, default=float))
    print(f"  wrote {args.json}")


if __name__ == "__main__":
    main()
