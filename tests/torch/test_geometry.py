"""Tensor rotations and rigid transforms against aimbot.geometry."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

from aimbot import axis_angle_to_matrix, invert_rigid, quat_to_matrix, rigid_transform  # noqa: E402
from aimbot.torch import geometry  # noqa: E402


@pytest.mark.parametrize("order", ["xyzw", "wxyz"])
def test_quaternions_to_matrices(order):
    quat = np.random.default_rng(0).normal(size=(50, 4))
    np.testing.assert_allclose(
        geometry.quat_to_matrix(torch.from_numpy(quat), order).numpy(), quat_to_matrix(quat, order), atol=1e-12
    )


def test_axis_angle_and_rigid_inverse():
    rotvec = np.random.default_rng(1).normal(size=(50, 3))
    rotvec[0] = 0.0
    rotation = geometry.axis_angle_to_matrix(torch.from_numpy(rotvec))
    np.testing.assert_allclose(rotation.numpy(), axis_angle_to_matrix(rotvec), atol=1e-12)
    transform = rigid_transform(rotation.numpy(), np.random.default_rng(2).normal(size=(50, 3)))
    np.testing.assert_allclose(
        geometry.invert_rigid(torch.from_numpy(transform)).numpy(), invert_rigid(transform), atol=1e-12
    )
