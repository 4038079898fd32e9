"""Ground contact: which sole points touch the floor, and how the ground reaction is shared.

Each foot has three sole points (heel, ball, toe tip; :attr:`body.Body.sole_point`). A point is
*planted* when it is within ``height_on`` of its planted height and slower than ``speed_on``
(horizontal); it is released when it rises above ``height_off`` or moves faster than
``speed_off``. The gap between the two thresholds (hysteresis) keeps contacts from flickering.
Once a foot is down, each of its sole points within ``height_off`` of the floor bears weight too.

The ground reaction is what the whole body needs from outside besides gravity (total force F and
moment M from the segments' motion). With any point planted:

- normal force ``N = max(F_z, 0)`` (the ground only pushes);
- the centre of pressure r that would produce M is computed; on each planted foot the point of
  its support line (first to last planted point) nearest r is taken, and with two feet the force
  is split so that the combined centre of pressure is the point between them nearest r;
- friction: the tangential force is that of F, limited to the cone ``|F_t| <= friction * N``.

Whatever the contacts cannot supply (pulling, too much friction, a moment that r outside the feet
would need, any force in flight) is left to the *residual* wrench at the root (see
:mod:`dynamics`): reported, never hidden.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .body import Body

MAX_CLEARANCE = 0.12  # m: the highest a sole point stands when planted (a planted height above this is not one)


@dataclass(frozen=True)
class ContactModel:
    """Floor and contact thresholds (m, m/s).

    Attributes:
        floor: height of the ground plane at the world origin (world z).
        slope: ``(2,)`` the plane's rise dz/dx, dz/dy (captures are not always level).
        clearance: ``(2, 3)`` height above the floor of each sole point when planted.
    """

    floor: float = 0.0
    slope: np.ndarray = field(default_factory=lambda: np.zeros(2))
    clearance: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    height_on: float = 0.03
    height_off: float = 0.05
    speed_on: float = 0.6
    speed_off: float = 1.0
    friction: float = 0.8

    def floor_height(self, xy: np.ndarray) -> np.ndarray:
        """Floor height (m) below horizontal positions ``(..., 2)``."""
        return self.floor + xy @ self.slope

    def depth(self, soles: np.ndarray) -> np.ndarray:
        """``(..., 2, 3)`` m: how far each sole point of ``soles (..., 2, 3, 3)`` is below its
        planted height (``clearance`` above the floor); < 0 where it is above it."""
        return self.floor_height(soles[..., :2]) + self.clearance - soles[..., 2]


def sole_positions(body: Body, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """World positions ``(..., T, 2, 3, 3)`` of the sole points, from joint origins and frames."""
    seg = body.sole_segment
    return position[..., seg, :] + np.einsum("...ij,...j->...i", rotation[..., seg, :, :], body.sole_point)


def rest_clearance(body: Body) -> np.ndarray:
    """``(2, 3)`` m: each sole point's height at rest above its foot's lowest (how high it stands
    when the foot stands as at rest), at most :data:`MAX_CLEARANCE`."""
    z = body.rest_sole_points()[..., 2]
    return np.clip(z - z.min(axis=-1, keepdims=True), 0.0, MAX_CLEARANCE)


def calibrate(soles: np.ndarray, dt: float, speed: np.ndarray | None = None) -> ContactModel:
    """A contact model fitted to a captured clip's sole points ``soles (..., T, 2, 3, 3)`` (the first
    motion of a batch): its floor plane and each sole point's planted height. ``speed``: the
    points' :func:`horizontal_speed`, where the caller has it already.

    Sole samples that barely move (under 0.3 m/s horizontally) are taken as planted. The floor is
    the plane through them (least squares, after removing each point's own planted height, twice);
    a point's planted height is the 10th percentile of its height above that plane while slow, at
    most 0.12 m. A clip with too few slow samples gets a level floor at its lowest sole point.
    """
    points = soles.reshape((-1,) + soles.shape[-4:])[0] if soles.ndim > 4 else soles  # (T, 2, 3, 3)
    if speed is None:
        speed = horizontal_speed(points, dt)
    elif speed.ndim > 3:
        speed = speed.reshape((-1,) + speed.shape[-3:])[0]
    slow = speed < 0.3
    z = points[..., 2]
    if slow.sum() < 12 or _distinct_rows(np.round(points[slow][:, :2], 2), 6) < 6:
        floor = float(np.percentile(z.min(axis=(1, 2)), 2))
        return ContactModel(floor=floor, clearance=np.clip(np.percentile(z, 5, axis=0) - floor, 0.0, MAX_CLEARANCE))
    # Only the slow samples enter the fit: (N,) and (N, 2) arrays of them, t-major like z[slow].
    xy, z_slow = points[..., :2][slow], z[slow]
    _, side, point = np.nonzero(slow)
    sole_point = 3 * side + point  # which of the six sole points each sample is

    def clearance_of(model: ContactModel) -> np.ndarray:
        above = z_slow - model.floor_height(xy)
        return _percentile_by_group(above, sole_point, 6, 10.0).reshape(2, 3)

    model = ContactModel(floor=float(np.percentile(z_slow, 2)))
    design = np.column_stack((np.ones(len(xy)), xy))
    for _ in range(2):
        clearance = clearance_of(model)
        target = z_slow - clearance[side, point]
        coef, *_ = np.linalg.lstsq(design, target, rcond=None)
        level = float(np.percentile(target - design @ coef, 10))  # the plane under the planted points
        model = ContactModel(floor=float(coef[0] + level), slope=coef[1:], clearance=np.clip(clearance, 0.0, MAX_CLEARANCE))
    return ContactModel(floor=model.floor, slope=model.slope, clearance=np.clip(clearance_of(model), 0.0, MAX_CLEARANCE))


def _percentile_by_group(values: np.ndarray, group: np.ndarray, groups: int, q: float) -> np.ndarray:
    """``(groups,)`` the ``q``-th percentile of ``values (N,)`` within each group (``group (N,)`` in
    0..groups-1), as ``np.percentile``'s linear method has it; 0 for an empty group. One sort for all."""
    count = np.bincount(group, minlength=groups)
    if not len(values):
        return np.zeros(groups)
    ordered = values[np.lexsort((values, group))]  # by group, then by value
    start, top = np.cumsum(count) - count, np.maximum(count - 1, 0)
    virtual = top * (q / 100.0)
    below = np.floor(virtual).astype(int)
    gamma = virtual - below
    low = ordered[np.minimum(start + below, len(ordered) - 1)]
    high = ordered[np.minimum(start + np.minimum(below + 1, top), len(ordered) - 1)]
    value = np.where(gamma >= 0.5, high - (high - low) * (1 - gamma), low + (high - low) * gamma)
    return np.where(count > 0, value, 0.0)


def _distinct_rows(rows: np.ndarray, enough: int) -> int:
    """``len(np.unique(rows, axis=0))``, or any count >= ``enough`` once that many are certain.

    Distinct rows among the first few are distinct in the whole, so a prefix usually settles it
    without sorting every row.
    """
    prefix = 64
    if len(rows) > prefix:
        found = len(np.unique(rows[:prefix], axis=0))
        if found >= enough:
            return found
    return len(np.unique(rows, axis=0))


def horizontal_speed(soles: np.ndarray, dt: float) -> np.ndarray:
    """``(..., T, 2, 3)`` m/s: how fast each sole point of ``soles (..., T, 2, 3, 3)`` moves along the floor."""
    if soles.shape[-4] < 2:
        return np.zeros(soles.shape[:-1])
    velocity = np.gradient(soles[..., :2], dt, axis=-4)
    return np.sqrt(_sum2(velocity[..., 0] * velocity[..., 0], velocity[..., 1] * velocity[..., 1]))  # the norm


def _sum2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``np.sum`` over an axis of two, ``x`` and ``y``, as numpy forms it (``(0 + x) + y``), without the
    reduction's per-element overhead on so short an axis."""
    out = np.add(x, 0.0)
    out += y
    return out


def _any3(flags: np.ndarray) -> np.ndarray:
    """``flags.any(axis=-1)`` for a last axis of three."""
    return flags[..., 0] | flags[..., 1] | flags[..., 2]


def detect(model: ContactModel, soles: np.ndarray, dt: float, speed: np.ndarray | None = None) -> np.ndarray:
    """Planted flags ``(..., T, 2, 3)`` for sole positions ``(..., T, 2, 3, 3)``, with hysteresis.
    ``speed``: the points' :func:`horizontal_speed`, where the caller has it already."""
    height = -model.depth(soles)
    if speed is None:
        speed = horizontal_speed(soles, dt)
    on = (height < model.height_on) & (speed < model.speed_on)
    off = (height > model.height_off) | (speed > model.speed_off)
    steps = np.arange(soles.shape[-4]).reshape((-1, 1, 1))
    last_on = np.maximum.accumulate(np.where(on, steps, -1), axis=-3)
    last_off = np.maximum.accumulate(np.where(off, steps, -1), axis=-3)
    planted = last_on > last_off
    # A foot that is down bears weight on every sole point near the floor, not only on those that
    # passed the stricter test (heel strike and toe-off are quick, and detection lags them).
    return planted | (_any3(planted)[..., None] & (height < model.height_off))


def ground_reaction(model: ContactModel, planted: np.ndarray, soles: np.ndarray, force: np.ndarray,
                    moment: np.ndarray) -> tuple:
    """Ground forces ``(..., T, 2, 3)`` on the left and right foot and their points ``(..., T, 2, 3)``.

    Args:
        planted: ``(..., T, 2, 3)`` flags. soles: ``(..., T, 2, 3, 3)`` sole point positions.
        force, moment: ``(..., T, 3)`` external force and moment about the world origin the body
            needs besides gravity.
    """
    # Reductions over the short axes (points, feet, x/y) are written out, in numpy's order of sums.
    p0, p1, p2 = planted[..., 0], planted[..., 1], planted[..., 2]
    feet_down = p0 | p1 | p2  # (..., T, 2)
    normal = np.where(feet_down[..., 0] | feet_down[..., 1], np.maximum(force[..., 2], 0.0), 0.0)
    flat = soles[..., :2]  # (..., T, 2, 3, 2)
    middle = np.add(flat[..., 0, 0, :], 0.0)  # the mean of the six sole points, summed in numpy's order
    for foot, point in ((0, 1), (0, 2), (1, 0), (1, 1), (1, 2)):
        middle += flat[..., foot, point, :]
    middle /= 6
    z = model.floor_height(middle)[..., None]  # (..., T, 1) under the feet
    fz = force[..., 2]
    safe = np.where(np.abs(fz) > 1e-6, fz, 1.0)
    cop = np.stack(((z[..., 0] * force[..., 0] - moment[..., 1]) / safe,
                    (moment[..., 0] + z[..., 0] * force[..., 1]) / safe), -1)
    heel, ball, tip = flat[..., 0, :], flat[..., 1, :], flat[..., 2, :]
    p0, p1, p2 = p0[..., None], p1[..., None], p2[..., None]
    a = np.where(p0, heel, np.where(p1, ball, np.where(p2, tip, heel)))  # first planted point (heel if none)
    b = np.where(p2, tip, np.where(p1, ball, np.where(p0, heel, tip)))  # last planted point (tip if none)
    count = np.maximum(feet_down.sum(axis=-1), 1)[..., None]
    middle = 0.5 * (a + b) * feet_down[..., None]
    fallback = _sum2(middle[..., 0, :], middle[..., 1, :]) / count  # no vertical force: mid-feet
    cop = np.where((np.abs(fz) > 1e-6)[..., None], cop, fallback)
    q = _closest_on_segment(a, b, cop[..., None, :])  # (..., T, 2, 2)
    both = feet_down.all(axis=-1)
    span = q[..., 1, :] - q[..., 0, :]
    lam = np.clip(_dot2(cop - q[..., 0, :], span) / np.maximum(_dot2(span, span), 1e-12), 0.0, 1.0)
    weight = np.where(both[..., None], np.stack((1 - lam, lam), -1), feet_down.astype(float))
    tangential = force[..., :2]
    limit = model.friction * normal
    size = np.sqrt(_dot2(tangential, tangential))  # the norm
    tangential = tangential * np.where(size > limit, limit / np.maximum(size, 1e-12), 1.0)[..., None]
    total = np.concatenate((tangential, normal[..., None]), axis=-1)
    contact_force = weight[..., None] * total[..., None, :]
    contact_point = np.concatenate((q, model.floor_height(q)[..., None]), axis=-1)
    return contact_force, contact_point


def _closest_on_segment(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(_dot2(p - a, ab) / np.maximum(_dot2(ab, ab), 1e-12), 0.0, 1.0)
    return a + t[..., None] * ab


def _dot2(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``np.sum(x * y, -1)`` for a last axis of two (x, y), summed as numpy does."""
    return _sum2(x[..., 0] * y[..., 0], x[..., 1] * y[..., 1])
