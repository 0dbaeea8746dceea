"""Cue stacks in the openpi wrapper: the trajectory runs through the end-effector of the episode's earlier
``infer`` calls, the chunk cue draws what ``set_chunk`` was given, and ``reset`` forgets both."""

import numpy as np
import pytest

import aimbot
from aimbot.errors import InputError
from aimbot.robot.openpi import DROID_SLOTS, AimbotPolicy
from aimbot.robot.step import augment_robot_frame

from .test_openpi import DEPTH_SCALES, _cell_calibration, _observation


class ZeroPolicy:
    """The wrapped policy; these tests look at what AimbotPolicy.transform draws."""

    def infer(self, obs):
        return {"actions": np.zeros((10, 8))}


def frames(policy, calibration, obs, style, inputs):
    ee = policy.ee_source(obs, calibration)
    rgb = {slot.camera: obs[slot.key] for slot in DROID_SLOTS}
    depth = {slot.camera: obs[slot.depth_key] for slot in DROID_SLOTS}
    return augment_robot_frame(calibration, rgb, depth, ee, style=style, inputs=inputs, depth_scale=DEPTH_SCALES).images


def test_trajectory_follows_earlier_calls_and_resets(cell):
    calibration = _cell_calibration(cell)
    policy = AimbotPolicy(ZeroPolicy(), calibration, style="trajectory", resize_to=None, depth_scale=DEPTH_SCALES)
    observations = [_observation(cell, calibration, step) for step in range(3)]
    positions = [policy.ee_source(obs, calibration).position for obs in observations]
    assert np.linalg.norm(positions[2] - positions[0]) > 0.005
    first = policy.transform(observations[0])
    for slot in DROID_SLOTS:  # no earlier call: the trajectory alone draws nothing
        np.testing.assert_array_equal(first[slot.key], observations[0][slot.key])
    policy.transform(observations[1])
    third = policy.transform(observations[2])
    expected = frames(policy, calibration, observations[2], "trajectory", aimbot.CueInputs(np.array(positions[:2])))
    drawn = 0
    for slot in DROID_SLOTS:
        np.testing.assert_array_equal(third[slot.key], expected[slot.camera])
        drawn += int((third[slot.key] != observations[2][slot.key]).any(axis=-1).sum())
    assert drawn > 0
    policy.reset()
    again = policy.transform(observations[2])
    for slot in DROID_SLOTS:
        np.testing.assert_array_equal(again[slot.key], observations[2][slot.key])


def test_chunk_cue_draws_the_chunk_given(cell):
    calibration = _cell_calibration(cell)
    policy = AimbotPolicy(ZeroPolicy(), calibration, style="default+chunk", resize_to=None, depth_scale=DEPTH_SCALES)
    obs = _observation(cell, calibration, 0)
    plain = policy.transform(obs)
    np.testing.assert_array_equal(plain["observation/exterior_image_1_left"],
                                  frames(policy, calibration, obs, "default", None)["left_shoulder"])  # fmt: skip
    chunk = np.tile([0.0, 0.0, -0.02, 0, 0, 0, 0, 0], (5, 1))
    policy.set_chunk(chunk)
    sent = policy.transform(obs)
    expected = frames(policy, calibration, obs, "default+chunk", aimbot.CueInputs(chunk=chunk))
    for slot in DROID_SLOTS:
        np.testing.assert_array_equal(sent[slot.key], expected[slot.camera])
    assert any((sent[s.key] != plain[s.key]).any() for s in DROID_SLOTS)
    with pytest.raises(InputError, match="chunk"):
        policy.set_chunk(np.zeros((3, 2)))
    with pytest.raises(InputError, match="style"):
        AimbotPolicy(ZeroPolicy(), calibration, style="default+nope")
