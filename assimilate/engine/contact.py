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


def sole_positions(body: Body, position: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """World positions ``(..., T, 2, 3, 3)`` of the sole points, from joint origins and frames."""
    seg = body.sole_segment
    return position[..., seg, :] + np.einsum("...ij,...j->...i", rotation[..., seg, :, :], body.sole_point)


def calibrate(body: Body, soles: np.ndarray, dt: float) -> ContactModel:
    """A contact model fitted to a captured clip: its floor plane and each sole point's planted height.

    Sole samples that barely move (under 0.3 m/s horizontally) are taken as planted. The floor is
    the plane through them (least squares, after removing each point's own planted height, twice);
    a point's planted height is the 10th percentile of its height above that plane while slow, at
    most 0.12 m. A clip with too few slow samples gets a level floor at its lowest sole point.
    """
    return _calibrate(soles, dt)


def _calibrate(soles: np.ndarray, dt: float, speed: np.ndarray | None = None) -> ContactModel:
    """:func:`calibrate`, given (optionally) ``_horizontal_speed(soles, dt)`` already computed."""
    points = soles.reshape((-1,) + soles.shape[-4:])[0] if soles.ndim > 4 else soles  # (T, 2, 3, 3)
    if speed is None:
        speed = _horizontal_speed(points, dt)
    elif speed.ndim > 3:
        speed = speed.reshape((-1,) + speed.shape[-3:])[0]
    slow = speed < 0.3
    z = points[..., 2]
    if slow.sum() < 12 or _distinct_rows(np.round(points[slow][:, :2], 2), 6) < 6:
        floor = float(np.percentile(z.min(axis=(1, 2)), 2))
        return ContactModel(floor=floor, clearance=np.clip(np.percentile(z, 5, axis=0) - floor, 0.0, 0.12))
    model = ContactModel(floor=float(np.percentile(z[slow], 2)))
    for _ in range(2):
        above = z - model.floor_height(points[..., :2])
        clearance = np.array([[np.percentile(above[:, s, i][slow[:, s, i]], 10) if slow[:, s, i].any() else 0.0
                               for i in range(3)] for s in range(2)])
        xy = points[..., :2][slow]
        target = (z - clearance)[slow]
        design = np.column_stack((np.ones(len(xy)), xy))
        coef, *_ = np.linalg.lstsq(design, target, rcond=None)
        level = float(np.percentile(target - design @ coef, 10))  # the plane under the planted points
        model = ContactModel(floor=float(coef[0] + level), slope=coef[1:], clearance=np.clip(clearance, 0.0, 0.12))
    above = z - model.floor_height(points[..., :2])
    clearance = np.array([[np.percentile(above[:, s, i][slow[:, s, i]], 10) if slow[:, s, i].any() else 0.0
                           for i in range(3)] for s in range(2)])
    return ContactModel(floor=model.floor, slope=model.slope, clearance=np.clip(clearance, 0.0, 0.12))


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


def _horizontal_speed(soles: np.ndarray, dt: float) -> np.ndarray:
    if soles.shape[-4] < 2:
        return np.zeros(soles.shape[:-1])
    return np.linalg.norm(np.gradient(soles[..., :2], dt, axis=-4), axis=-1)


def detect(model: ContactModel, soles: np.ndarray, dt: float) -> np.ndarray:
    """Planted flags ``(..., T, 2, 3)`` for sole positions ``(..., T, 2, 3, 3)``, with hysteresis."""
    return _detect(model, soles, dt)


def _detect(model: ContactModel, soles: np.ndarray, dt: float, speed: np.ndarray | None = None) -> np.ndarray:
    """:func:`detect`, given (optionally) ``_horizontal_speed(soles, dt)`` already computed."""
    height = soles[..., 2] - model.floor_height(soles[..., :2]) - model.clearance
    if speed is None:
        speed = _horizontal_speed(soles, dt)
    on = (height < model.height_on) & (speed < model.speed_on)
    off = (height > model.height_off) | (speed > model.speed_off)
    steps = np.arange(soles.shape[-4]).reshape((-1, 1, 1))
    last_on = np.maximum.accumulate(np.where(on, steps, -1), axis=-3)
    last_off = np.maximum.accumulate(np.where(off, steps, -1), axis=-3)
    planted = last_on > last_off
    # A foot that is down bears weight on every sole point near the floor, not only on those that
    # passed the stricter test (heel strike and toe-off are quick, and detection lags them).
    return planted | (planted.any(axis=-1, keepdims=True) & (height < model.height_off))


def ground_reaction(model: ContactModel, planted: np.ndarray, soles: np.ndarray, force: np.ndarray,
                    moment: np.ndarray) -> tuple:
    """Ground forces ``(..., T, 2, 3)`` on the left and right foot and their points ``(..., T, 2, 3)``.

    Args:
        planted: ``(..., T, 2, 3)`` flags. soles: ``(..., T, 2, 3, 3)`` sole point positions.
        force, moment: ``(..., T, 3)`` external force and moment about the world origin the body
            needs besides gravity.
    """
    feet_down = planted.any(axis=-1)  # (..., T, 2)
    normal = np.where(feet_down.any(axis=-1), np.maximum(force[..., 2], 0.0), 0.0)
    z = model.floor_height(soles[..., :2].mean(axis=(-3, -2)))[..., None]  # (..., T, 1) under the feet
    fz = force[..., 2]
    safe = np.where(np.abs(fz) > 1e-6, fz, 1.0)
    cop = np.stack(((z[..., 0] * force[..., 0] - moment[..., 1]) / safe,
                    (moment[..., 0] + z[..., 0] * force[..., 1]) / safe), -1)
    flat = soles[..., :2]  # (..., T, 2, 3, 2)
    first = np.argmax(planted, axis=-1)
    last = 2 - np.argmax(planted[..., ::-1], axis=-1)
    a = np.take_along_axis(flat, first[..., None, None], axis=-2)[..., 0, :]
    b = np.take_along_axis(flat, last[..., None, None], axis=-2)[..., 0, :]
    count = np.maximum(feet_down.sum(axis=-1), 1)[..., None]
    fallback = (0.5 * (a + b) * feet_down[..., None]).sum(axis=-2) / count  # no vertical force: mid-feet
    cop = np.where((np.abs(fz) > 1e-6)[..., None], cop, fallback)
    q = _closest_on_segment(a, b, cop[..., None, :])  # (..., T, 2, 2)
    both = feet_down.all(axis=-1)
    span = q[..., 1, :] - q[..., 0, :]
    lam = np.clip(np.sum((cop - q[..., 0, :]) * span, -1) / np.maximum(np.sum(span * span, -1), 1e-12), 0.0, 1.0)
    weight = np.where(both[..., None], np.stack((1 - lam, lam), -1), feet_down.astype(float))
    tangential = force[..., :2]
    limit = model.friction * normal
    size = np.linalg.norm(tangential, axis=-1)
    tangential = tangential * np.where(size > limit, limit / np.maximum(size, 1e-12), 1.0)[..., None]
    total = np.concatenate((tangential, normal[..., None]), axis=-1)
    contact_force = weight[..., None] * total[..., None, :]
    contact_point = np.concatenate((q, model.floor_height(q)[..., None]), axis=-1)
    return contact_force, contact_point


def _closest_on_segment(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return a + t[..., None] * ab
