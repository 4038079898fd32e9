"""Synthetic motions with known answers for the engine tests."""
import numpy as np

from assimilate.engine.body import standard_body
from assimilate.engine.motion import Motion
from assimilate.engine.parts import standard_preset
from assimilate.engine.rotations import rotvec_to_quat


def body():
    return standard_body(standard_preset())


def still(b, states=12, dt=1 / 30, root=None):
    """The rest pose held still: ``Motion`` with T = ``states``."""
    q = np.zeros((states, b.segment_count, 4))
    q[..., 0] = 1.0
    root = b.joint_offset[0] if root is None else np.asarray(root, float)
    return Motion(dt, np.tile(root, (states, 1)), q)


def with_rotation(motion, segment, rotvec):
    """A copy of ``motion`` with one segment turned by a constant rotation vector."""
    rotation = motion.rotation.copy()
    rotation[..., segment, :] = rotvec_to_quat(np.asarray(rotvec, float))
    return Motion(motion.dt, motion.root_position.copy(), rotation)


def smooth_random(b, states=90, dt=1 / 30, seed=0, amplitude=0.4, root_height=None, batch=()):
    """Smooth random joint motion (sums of sinusoids), root moving too; shape ``batch + (T, ...)``."""
    rng = np.random.default_rng(seed)
    t = np.arange(states) * dt
    shape = batch + (b.segment_count, 3)
    freq = rng.uniform(0.3, 1.5, shape + (3,))
    phase = rng.uniform(0, 2 * np.pi, shape + (3,))
    amp = rng.uniform(0, amplitude / 3, shape + (3,))
    rotvec = np.sum(amp[..., None, :, :, :] * np.sin(2 * np.pi * freq[..., None, :, :, :] * t[:, None, None, None]
                                                       + phase[..., None, :, :, :]), axis=-1)
    rotation = rotvec_to_quat(rotvec)
    root = np.zeros(batch + (states, 3))
    root[..., :] = b.joint_offset[0] if root_height is None else (0.0, 0.0, root_height)
    root = root + 0.1 * np.sin(2 * np.pi * 0.5 * t[:, None] + rng.uniform(0, 6, batch + (1, 3)))
    return Motion(dt, root, rotation)
