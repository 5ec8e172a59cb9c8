"""Unit quaternions on components: the rotation kinematics every 3-D member shares.

A quaternion is a tuple ``(w, x, y, z)`` of equal-shaped arrays, a vector a tuple ``(x, y, z)``.  Every
product is written out on whole components, so that neither the joints' deflections nor their derivatives
slice a component out of a packed array: on XLA:CPU the transpose of each such slice is a padded array of
its own, one kernel each (benchmarks/DECISIONS.md#xla-cpu-layout).

The orientation of a segment relative to its reference frame is ``Q_z(theta) (x) Q_y(phi_y) (x)
Q_x(phi_x)``, the last two in the Cayley form ``normalise(1, phi / 2)`` (a turn by ``2 atan(phi / 2)``):
smooth everywhere a cable or a pole goes, the planar model exactly at ``phi = 0``, and its mass matrix
diagonal at the reference (`jaxcable.physics.spatial` says why the twist comes last).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .trigonometry import sincos

__all__ = ["orientation", "orientation_angles", "axis", "cross", "rotate", "conjugate", "relative", "multiply",
           "log", "matrix", "rotation_vector", "frame_quaternion", "body_angular_velocity",
           "cardan_twist"]

#: Below this squared sine of half the relative angle, the rotation vector uses its series (smooth at 0).
_SMALL = 1e-12


def orientation(theta, phi_x, phi_y):
    """``Q_z(theta) (x) normalise(1, 0, phi_y / 2, 0) (x) normalise(1, phi_x / 2, 0, 0)`` as components
    ``(w, x, y, z)``: ``Q_z(theta) (x) (1, a, b, -a b) / sqrt((1 + a^2) (1 + b^2))``, ``a, b = phi / 2``."""
    a, b = 0.5 * phi_x, 0.5 * phi_y
    ab = a * b
    inverse_norm = jax.lax.rsqrt(1.0 + a * a + b * b + ab * ab)  # the two factors' norms, multiplied
    c, s = (part * inverse_norm for part in sincos(0.5 * theta))
    return c + s * ab, c * a - s * b, c * b + s * a, s - c * ab


def orientation_angles(w, x, y, z):
    """``(theta, phi_x, phi_y)`` [rad] of unit quaternions' components (the inverse of `orientation`): the
    z-y-x angles of the rotation, the last two in the Cayley form ``phi = 2 tan(angle / 2)``; for bendings
    out of the plane below 90 degrees."""
    yaw = jnp.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    pitch = jnp.arcsin(jnp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    roll = jnp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    return yaw, 2.0 * jnp.tan(0.5 * roll), 2.0 * jnp.tan(0.5 * pitch)


def axis(w, x, y, z):
    """``R(Q) e_x``: a segment's axis in the inertial frame, components ``(x, y, z)``."""
    return w * w + x * x - y * y - z * z, 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)


def cross(u, v):
    """The cross product ``u x v`` of two vectors' components."""
    return u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]


def rotate(quaternion, v):
    """``R(Q) v`` for a unit quaternion ``Q = (w, u)``: ``v + w t + u x t`` with ``t = 2 u x v``."""
    w, u = quaternion[0], tuple(quaternion[1:])
    t = tuple(2.0 * c for c in cross(u, v))
    return tuple(vi + w * ti + ci for vi, ti, ci in zip(v, t, cross(u, t), strict=True))


def conjugate(quaternion):
    """The inverse of a unit quaternion."""
    return quaternion[0], -quaternion[1], -quaternion[2], -quaternion[3]


def relative(left, right):
    """``conj(left) (x) right``: the rotation from the frame ``left`` to ``right``, in ``left``."""
    aw, ax, ay, az = conjugate(left)
    bw, bx, by, bz = right
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def multiply(a, b):
    """The product ``a (x) b``: first ``b`` in the frame ``a``, then ``a``."""
    return relative(conjugate(a), b)


def log(w, x, y, z):
    """The rotation vector ``2 atan2(|v|, w) v / |v|`` of a unit quaternion's components, through its
    series near the identity so that it is smooth (and twice differentiable) there."""
    s2 = x * x + y * y + z * z
    small = s2 < _SMALL
    safe = jnp.where(small, 1.0, s2)
    inverse_sine = jax.lax.rsqrt(safe)
    exact = jnp.arctan2(safe * inverse_sine, w) * inverse_sine
    inverse_w = 1.0 / w
    t = s2 * inverse_w * inverse_w
    series = (1.0 - t / 3.0 + t * t / 5.0) * inverse_w
    factor = 2.0 * jnp.where(small, series, exact)
    return factor * x, factor * y, factor * z


def cardan_twist(relative, member_on_right: bool):
    """The Cardan (z-y-x) twist angle [rad] of a joint's relative rotation ``relative = Q_left^* Q_right``
    (components): ``atan2(2 (w x + y z), 1 - 2 (x^2 + y^2))`` when the twisting member is on the right
    (a wall on the left); for a member on the left, that of the inverse (w, -x, -y, -z), negated, so that
    both forms agree to first order.  What a universal joint holds (`physics.model.EndCondition`)."""
    w, x, y, z = relative
    across = 1.0 - 2.0 * (x * x + y * y)
    if member_on_right:
        return jnp.arctan2(2.0 * (w * x + y * z), across)
    return -jnp.arctan2(2.0 * (y * z - w * x), across)


def matrix(quaternion):
    """``R(Q) (3, 3)``: the axes of the frame of a unit quaternion ``(4,)`` as columns."""
    return jnp.stack([jnp.stack(rotate(tuple(quaternion), tuple(e))) for e in jnp.eye(3)], axis=1)


def rotation_vector(a):
    """The rotation vector ``(..., 3)`` [rad] of unit quaternions ``a (..., 4)`` (see `log`)."""
    return jnp.stack(log(*jnp.moveaxis(a, -1, 0)), axis=-1)


def frame_quaternion(frame):
    """The unit quaternion ``(4,)`` of a rotation matrix ``frame (3, 3)`` (its columns the frame's axes in
    the inertial frame), by Shepperd's method (the largest of the four candidates, stable everywhere)."""
    r = jnp.asarray(frame)
    trace = r[0, 0] + r[1, 1] + r[2, 2]
    candidates = jnp.stack([
        jnp.stack([1.0 + trace, r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]),
        jnp.stack([r[2, 1] - r[1, 2], 1.0 + 2.0 * r[0, 0] - trace, r[0, 1] + r[1, 0], r[0, 2] + r[2, 0]]),
        jnp.stack([r[0, 2] - r[2, 0], r[0, 1] + r[1, 0], 1.0 + 2.0 * r[1, 1] - trace, r[1, 2] + r[2, 1]]),
        jnp.stack([r[1, 0] - r[0, 1], r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1.0 + 2.0 * r[2, 2] - trace]),
    ])
    best = jnp.argmax(jnp.stack([trace, r[0, 0], r[1, 1], r[2, 2]]))
    q = candidates[best]
    q = q / jnp.linalg.norm(q)
    return q * jnp.where(q[0] < 0.0, -1.0, 1.0)


def body_angular_velocity(theta, phi, theta_dot, phi_dot) -> jax.Array:
    """``(size, 3)`` each segment's angular velocity in its body frame [rad/s] (about its axis, then the two
    transverse axes), ``2 vec(Q^* dQ/dt)`` of the orientation quaternion `orientation`, at the angles
    ``theta (size,)``, ``phi (size, 2)`` moving at ``theta_dot``, ``phi_dot`` [rad/s].  A constant reference
    frame in front of the orientation does not change it."""
    quaternion, rate = jax.jvp(lambda t, p: orientation(t, p[:, 0], p[:, 1]), (theta, phi), (theta_dot, phi_dot))
    return 2.0 * jnp.stack(relative(quaternion, rate)[1:], axis=1)
