"""Rotation helpers with known answers."""
import numpy as np

from assimilate.engine.rotations import quat_mean, quat_multiply, rotvec_to_quat


def test_the_mean_of_turns_either_side_of_a_rotation_is_that_rotation_whatever_their_signs():
    centre = rotvec_to_quat(np.array([[0.3, -0.2, 0.5], [0.0, 1.0, 0.0]]))  # (B = 2, 4)
    turns = rotvec_to_quat(np.array([[0.0, 0.0, 0.4], [0.0, 0.0, -0.4], [0.2, 0.1, 0.0], [-0.2, -0.1, 0.0]]))
    q = quat_multiply(centre[None], turns[:, None])  # (T = 4, B, 4)
    q[1::2] *= -1.0  # the same rotations, every other with its quaternion's sign flipped
    mean = quat_mean(q)
    np.testing.assert_allclose(mean * np.sign(mean[:, :1]), centre * np.sign(centre[:, :1]), atol=1e-12)
    assert mean.shape == (2, 4)
