"""The component-first layout that kinematics, dynamics, costs and the estimates share, and the
chunks the hot paths work in.

A *plane* array has the components FIRST: quaternions ``(4, ...)``, vectors ``(3, ...)``,
matrices ``(3, 3, ...)``, so that every arithmetic step runs over contiguous memory; operands
broadcast over the trailing axes. Results are kept as planes ``(C..., M, T[, B])`` (M motions of
T states, B segments) and shown components-last (:func:`components_last`).

The work runs over chunks of about :data:`CHUNK_STATES` states (:func:`chunks`: whole short
motions of a batch, or windows of a long clip), so that the working set stays in cache and long
clips need little memory beyond their results.
"""
from __future__ import annotations

import numpy as np

CHUNK_STATES = 512  # states per chunk (several short motions, or a window of a long clip): fastest here


def chunks(count: int, states: int, overlap: int):
    """Chunks of ``count`` motions of ``states`` states: ``(m0, m1, w0, w1, s0, s1)``.

    Motions m0:m1, states w0:w1 computed (the window), states s0:s1 of it kept. Short motions go
    whole, several at a time; a long one goes in windows that reach ``overlap`` states beyond the
    kept ones (so derivatives there see their neighbours) and are never shorter than 3 states.
    """
    if states <= CHUNK_STATES:
        step = max(1, CHUNK_STATES // states)
        for m0 in range(0, count, step):
            yield m0, min(m0 + step, count), 0, states, 0, states
        return
    bounds = list(range(0, states, CHUNK_STATES)) + [states]
    if bounds[-1] - bounds[-2] < 2:  # a last chunk of one state joins the one before
        del bounds[-2]
    for m in range(count):
        for s0, s1 in zip(bounds[:-1], bounds[1:]):
            yield m, m + 1, max(s0 - overlap, 0), min(s1 + overlap, states), s0, s1


def put(out: np.ndarray, where: tuple, planes: np.ndarray, keep: slice = slice(None), segments: bool = True) -> None:
    """Write a window's planes ``(C..., m, t[, B])``, its states ``keep``, into ``out`` of the same
    layout ``(C..., M, T[, B])`` at ``where`` (the motions and states slices)."""
    tail = (slice(None),) if segments else ()
    out[(Ellipsis,) + where + tail] = planes[(Ellipsis, slice(None), keep) + tail]


def components_last(planes: np.ndarray, batch: tuple, segments: bool = True) -> np.ndarray:
    """The ``(*batch, T[, B], C...)`` view of results stored as planes ``(C..., M, T[, B])``, M = prod(batch).

    Results are kept component-first, the layout they are computed in (writing them is a block
    copy, and later steps read whole contiguous planes); the fields show the documented shape.
    """
    lead = planes.ndim - (3 if segments else 2)
    view = np.moveaxis(planes, tuple(range(lead)), tuple(range(-lead, 0)))
    return view.reshape(batch + view.shape[1:])


def qmul_planes(a: np.ndarray, b: np.ndarray, conj_a: bool = False, conj_b: bool = False) -> np.ndarray:
    """Hamilton product of quaternion planes ``(4, ...)``; ``conj_a``/``conj_b`` conjugate an operand first."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    # Conjugation only flips signs, so it goes into the signs of the products (exactly the same
    # sums as negating the operands first, without copies of them): sa, sb the signs of a's and
    # b's vector parts, s = sa sb that of a product of two vector parts.
    sa, sb = (-1 if conj_a else 1), (-1 if conj_b else 1)
    s = sa * sb
    first = -aw if conj_b else aw  # aw times b's (flipped) vector part
    out = np.empty((4,) + np.broadcast_shapes(aw.shape, bw.shape))
    w, x, y, z = out
    np.multiply(aw, bw, out=w)
    _accumulate(w, -s, ax, bx)
    _accumulate(w, -s, ay, by)
    _accumulate(w, -s, az, bz)
    np.multiply(first, bx, out=x)
    _accumulate(x, sa, ax, bw)
    _accumulate(x, s, ay, bz)
    _accumulate(x, -s, az, by)
    np.multiply(first, by, out=y)
    _accumulate(y, -s, ax, bz)
    _accumulate(y, sa, ay, bw)
    _accumulate(y, s, az, bx)
    np.multiply(first, bz, out=z)
    _accumulate(z, s, ax, by)
    _accumulate(z, -s, ay, bx)
    _accumulate(z, sa, az, bw)
    return out


def _accumulate(out: np.ndarray, sign: int, p: np.ndarray, q: np.ndarray) -> None:
    """``out += p * q`` (sign > 0) or ``out -= p * q``, in place."""
    if sign > 0:
        out += p * q
    else:
        out -= p * q


def qmatrix_planes(q: np.ndarray) -> np.ndarray:
    """Rotation matrix planes ``(3, 3, ...)`` of quaternion planes ``(4, ...)`` (any norm; zero -> identity)."""
    w, x, y, z = q
    n2 = w * w + x * x + y * y + z * z
    s = np.divide(2.0, n2, out=np.zeros_like(n2), where=n2 > 1e-24)  # 2/|q|^2 normalises on the fly
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    m = np.empty((3, 3) + w.shape)
    np.subtract(1.0, yy + zz, out=m[0, 0])
    np.subtract(xy, wz, out=m[0, 1])
    np.add(xz, wy, out=m[0, 2])
    np.add(xy, wz, out=m[1, 0])
    np.subtract(1.0, xx + zz, out=m[1, 1])
    np.subtract(yz, wx, out=m[1, 2])
    np.subtract(xz, wy, out=m[2, 0])
    np.add(yz, wx, out=m[2, 1])
    np.subtract(1.0, xx + yy, out=m[2, 2])
    return m


def qrotvec_planes(q: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """``scale`` times the shortest-arc rotation vectors ``(3, ...)`` of quaternion planes ``(4, ...)`` (any norm)."""
    w, v = q[0], q[1:]
    sin_half = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    angle = np.arctan2(sin_half, np.abs(w))  # half angle in [0, pi/2]: the arc of +q or -q, whichever is shorter
    factor = angle / np.maximum(sin_half, 1e-300)  # exact for tiny angles too: atan2 is accurate there
    factor *= 2.0 * scale
    np.copysign(factor, w, out=factor)  # w < 0: the shorter arc is that of -q
    return v * factor


def rotate_planes(m: np.ndarray, v: np.ndarray, transpose: bool = False) -> np.ndarray:
    """``m @ v`` (or ``m.T @ v``) for matrix planes ``(3, 3, ...)`` and vector planes ``(3, ...)``."""
    if transpose:
        m = m.swapaxes(0, 1)
    missing = v.ndim - 1 - (m.ndim - 2)
    if missing > 0:  # a constant matrix per segment against many states: align the trailing axes
        m = m.reshape(m.shape[:2] + (1,) * missing + m.shape[2:])
    out = m[:, 0] * v[0]
    out += m[:, 1] * v[1]
    out += m[:, 2] * v[2]
    return out


def cross_planes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of vector planes ``(3, ...)``."""
    out = np.empty((3,) + np.broadcast_shapes(a[0].shape, b[0].shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out
