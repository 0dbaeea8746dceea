"""The simulator pictures of docs/cues.md: the extra cues on a real robosuite Lift frame (docs/images/cues_sim.png).

    MUJOCO_GL=osmesa python scripts/make_cue_pictures.py [--step 30]

The gripper first moves sideways (``--detour`` steps along +y), then the scripted grasp of ``aimbot demo`` runs
it back to the cube; at frame ``--step`` the pose history is the grip-site positions
of the frames before it and the "predicted" chunk is the next 10 OSC_POSE actions the script really sends
(delta actions, 0.05 m per unit: the ``chunk_osc`` cue). Lift's robot base is not rotated in the world, so
world = base for the axes and the actions. Columns: agentview (fixed) | robot0_eye_in_hand (wrist); rows:
the core cues, then ``default+trajectory``, ``default+axes``, ``default+chunk_osc`` and all of them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROWS = ("default", "default+trajectory", "default+axes", "default+chunk_osc", "default+trajectory+axes+chunk_osc")
CHUNK_STEPS = 10
SIDEWAYS = np.array([0.0, 0.8, 0.3, 0.0, 0.0, 0.0, -1.0])  # OSC_POSE: +y and a little up, gripper open


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--step", type=int, default=22, help="the frame drawn (steps from the reset)")
    parser.add_argument("--detour", type=int, default=12, help="steps the gripper first moves sideways")
    parser.add_argument("--size", type=int, default=256)
    args = parser.parse_args()
    from PIL import Image, ImageDraw

    from aimbot import CueInputs, augment
    from aimbot.io import save_png
    from aimbot.sim import make_env
    from aimbot.sim.demo import OpenAs, ScriptedGrasp
    from aimbot.sim.obs import ee_from_obs, views_from_obs
    from aimbot.sim.orientation import robosuite_orientation

    env = make_env("Lift", width=args.size, height=args.size, seed=0)
    controller = ScriptedGrasp()
    orientation = robosuite_orientation()
    cameras = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}
    positions, actions = [], []
    obs = env.reset()
    frame = None
    try:
        for t in range(args.step + CHUNK_STEPS):
            if t == args.step:
                views = views_from_obs(env, obs, cameras, orientation)
                frame = (views, ee_from_obs(obs, open_rule=OpenAs(controller.gripper_open)))
            positions.append(np.array(obs["robot0_eef_pos"], dtype=np.float64))
            action = SIDEWAYS if t < args.detour else controller(obs)
            actions.append(action)
            obs, _, _, _ = env.step(action)
    finally:
        env.close()
    assert frame is not None
    views, ee = frame
    inputs = CueInputs(history=np.array(positions[: args.step]), chunk=np.array(actions[args.step :]))
    rows = []
    for name in ROWS:
        images = augment(views, ee, style=name, inputs=inputs).images
        tile = Image.fromarray(np.concatenate([images[c] for c in cameras], axis=1))
        ImageDraw.Draw(tile).text((6, 4), name, fill=(255, 255, 255))
        rows.append(np.asarray(tile))
    path = save_png(ROOT / "docs" / "images" / "cues_sim.png", np.concatenate(rows, axis=0))
    print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
