"""Rotations: matrices (the model's representation), unit quaternions, the paper's Euler angles and
screw (axis-angle) coordinates.

Conventions:

* quaternions are ``(w, x, y, z)``, unit norm, ``w >= 0`` on output (ROS messages use x, y, z, w:
  convert at the message boundary);
* the paper's Euler angles (alpha, beta, gamma) are rotations about the fixed x, y and z axes in that
  order, ``R = Rz(gamma) Ry(beta) Rx(alpha)`` (roll, pitch, yaw);
* screw coordinates (paper eq. 21c) are an angle theta (rad) about a unit axis s: the rotation vector
  ``theta * s``.

Conversions that are not on the integration hot path use scipy's Rotation; ``skew``, ``exp_so3``
and ``log_so3`` are written out because they run at every integrator stage.
All functions accept leading batch dimensions.
"""

from __future__ import annotations

import math

import numpy as np

from stewart_ros.model.jit import njit


def _rotation():
    """scipy's Rotation, imported at the first batch conversion: scipy.spatial takes ~1 s to import
    here, which every node's start and `--help` would otherwise pay."""
    from scipy.spatial.transform import Rotation

    return Rotation


def skew(v: np.ndarray) -> np.ndarray:
    """The cross-product matrix [v]x with [v]x @ u == v x u; shape (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


def exp_so3(rotation_vector: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), Rodrigues' formula, accurate near zero."""
    phi = np.asarray(rotation_vector, dtype=float)
    if phi.ndim == 1:
        x, y, z = phi.tolist()
        t2 = x * x + y * y + z * z
        if t2 < 1e-8:
            a, b = 1.0 - t2 / 6.0 + t2 * t2 / 120.0, 0.5 - t2 / 24.0 + t2 * t2 / 720.0
        else:
            t = math.sqrt(t2)
            a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
        return np.array(
            [
                [1 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y],
                [b * x * y + a * z, 1 - b * (x * x + z * z), b * y * z - a * x],
                [b * x * z - a * y, b * y * z + a * x, 1 - b * (x * x + y * y)],
            ]
        )
    theta2 = np.sum(phi * phi, axis=-1)[..., None, None]
    theta = np.sqrt(theta2)
    small = theta2 < 1e-8
    safe = np.where(small, 1.0, theta)
    # Taylor series below 1e-4 rad keep full precision where sin(t)/t and (1-cos t)/t^2 cancel.
    a = np.where(small, 1.0 - theta2 / 6.0 + theta2**2 / 120.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta2 / 24.0 + theta2**2 / 720.0, (1.0 - np.cos(safe)) / (safe * safe))
    k = skew(phi)
    return np.eye(3) + a * k + b * (k @ k)


# Single rotations take closed-form paths (a few microseconds; scipy's Rotation costs ~20-50 us per
# object, too much at 1 kHz); batches go through scipy.


def log_so3(rotation: np.ndarray) -> np.ndarray:
    """Rotation vector (rad, angle in [0, pi]) of a rotation matrix."""
    rotation = np.asarray(rotation, dtype=float)
    if rotation.ndim == 2:
        w, x, y, z = _matrix_to_quaternion_single(rotation)
        vector_norm = math.sqrt(x * x + y * y + z * z)
        if vector_norm < 1e-300:
            return np.zeros(3)
        # 2 atan2(|v|, w) is accurate at every angle (arccos of the trace is not near 0 and pi).
        scale = 2.0 * math.atan2(vector_norm, w) / vector_norm
        return np.array([x * scale, y * scale, z * scale])
    return _rotation().from_matrix(rotation).as_rotvec()


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """(w, x, y, z) -> rotation matrix. The quaternion is normalised first."""
    q = np.asarray(quaternion, dtype=float)
    if q.ndim == 1:
        n = math.sqrt(float(q @ q))
        w, x, y, z = (float(v) / n for v in q)
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
    return _rotation().from_quat(q, scalar_first=True).as_matrix()


def _matrix_to_quaternion_single(r: np.ndarray) -> tuple[float, float, float, float]:
    """Shepperd's method: divide by the largest of the four candidates, so no precision is lost."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r.tolist()
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(sum(v * v for v in q))
    sign = -1.0 if q[0] < 0 else 1.0
    return (sign * q[0] / n, sign * q[1] / n, sign * q[2] / n, sign * q[3] / n)


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z) with w >= 0."""
    rotation = np.asarray(rotation, dtype=float)
    if rotation.ndim == 2:
        return np.array(_matrix_to_quaternion_single(rotation))
    return _rotation().from_matrix(rotation).as_quat(canonical=True, scalar_first=True)


def euler_to_matrix(euler: np.ndarray) -> np.ndarray:
    """The paper's Euler angles (alpha, beta, gamma), rad, -> R = Rz(gamma) Ry(beta) Rx(alpha)."""
    return _rotation().from_euler("xyz", np.asarray(euler, dtype=float)).as_matrix()


def matrix_to_euler(rotation: np.ndarray) -> np.ndarray:
    """R -> the paper's Euler angles (alpha, beta, gamma), rad; beta in [-pi/2, pi/2]."""
    return _rotation().from_matrix(np.asarray(rotation, dtype=float)).as_euler("xyz")


def axis_angle_to_matrix(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Screw coordinates (unit axis s, angle theta in rad; paper eq. 21c) -> rotation matrix."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return exp_so3(axis * np.asarray(angle, dtype=float)[..., None])


def matrix_to_axis_angle(rotation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrix -> (unit axis, angle in [0, pi]); the axis is x for the identity."""
    phi = log_so3(rotation)
    angle = np.linalg.norm(phi, axis=-1)
    axis = np.where(angle[..., None] > 1e-12, phi / np.where(angle > 1e-12, angle, 1.0)[..., None], [1.0, 0.0, 0.0])
    return axis, angle


def euler_rates_to_angular_velocity(euler: np.ndarray, euler_rates: np.ndarray) -> np.ndarray:
    """Angular velocity in the fixed frame (rad/s) of Euler angles (alpha, beta, gamma) changing at
    the given rates; R = Rz(gamma) Ry(beta) Rx(alpha)."""
    euler = np.asarray(euler, dtype=float)
    rates = np.asarray(euler_rates, dtype=float)
    beta, gamma = euler[..., 1], euler[..., 2]
    cb, sb, cg, sg = np.cos(beta), np.sin(beta), np.cos(gamma), np.sin(gamma)
    # omega = gamma' z + Rz(gamma) (beta' y + Ry(beta) alpha' x)
    wx = cg * cb * rates[..., 0] - sg * rates[..., 1]
    wy = sg * cb * rates[..., 0] + cg * rates[..., 1]
    wz = -sb * rates[..., 0] + rates[..., 2]
    return np.stack([wx, wy, wz], axis=-1)


def rotation_angle_between(rotation_a: np.ndarray, rotation_b: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, pi]) of the rotation that takes rotation_a to rotation_b."""
    relative = np.swapaxes(rotation_a, -1, -2) @ rotation_b
    # The norm of the log, not arccos((trace - 1) / 2): arccos loses half the digits near 0.
    return np.linalg.norm(log_so3(relative), axis=-1)


# -- compiled, for the per-step kernels (one state, written into the caller's arrays) --------------


@njit
def exp_so3_times(x, y, z, R, out):
    """out <- exp([phi]x) R for the rotation vector phi = (x, y, z): Rodrigues' formula, with the
    Taylor series where sin(t)/t and (1 - cos t)/t^2 cancel."""
    theta2 = x * x + y * y + z * z
    if theta2 < 1e-8:
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        theta = np.sqrt(theta2)
        a = np.sin(theta) / theta
        b = (1.0 - np.cos(theta)) / theta2
    e00, e01, e02 = 1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y
    e10, e11, e12 = b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x
    e20, e21, e22 = b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)
    for c in range(3):
        r0, r1, r2 = R[0, c], R[1, c], R[2, c]
        out[0, c] = e00 * r0 + e01 * r1 + e02 * r2
        out[1, c] = e10 * r0 + e11 * r1 + e12 * r2
        out[2, c] = e20 * r0 + e21 * r1 + e22 * r2


@njit
def exp_so3_into(x, y, z, out):
    """out (3, 3) <- exp([phi]x) for the rotation vector phi = (x, y, z), rad: exp_so3's formulas for one
    rotation vector, operation for operation (so the same bits)."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a, b = 1.0 - t2 / 6.0 + t2 * t2 / 120.0, 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = np.sqrt(t2)
        a, b = np.sin(t) / t, (1.0 - np.cos(t)) / t2
    out[0, 0], out[0, 1], out[0, 2] = 1 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y
    out[1, 0], out[1, 1], out[1, 2] = b * x * y + a * z, 1 - b * (x * x + z * z), b * y * z - a * x
    out[2, 0], out[2, 1], out[2, 2] = b * x * z - a * y, b * y * z + a * x, 1 - b * (x * x + y * y)


@njit
def log_so3_into(R, out):
    """out <- the rotation vector (rad, angle in [0, pi]) of R: Shepperd's quaternion, then
    2 atan2(|v|, w) v / |v| (accurate at every angle)."""
    m00, m01, m02 = R[0, 0], R[0, 1], R[0, 2]
    m10, m11, m12 = R[1, 0], R[1, 1], R[1, 2]
    m20, m21, m22 = R[2, 0], R[2, 1], R[2, 2]
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * np.sqrt(max(1.0 + trace, 0.0))
        w, x, y, z = 0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * np.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        w, x, y, z = (m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s
    elif m11 >= m22:
        s = 2.0 * np.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        w, x, y, z = (m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s
    else:
        s = 2.0 * np.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        w, x, y, z = (m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    vector_norm = np.sqrt(x * x + y * y + z * z)
    if vector_norm < 1e-300:
        out[0] = out[1] = out[2] = 0.0
        return
    scale = 2.0 * np.arctan2(vector_norm, w) / vector_norm
    out[0], out[1], out[2] = x * scale, y * scale, z * scale


@njit
def left_jacobian_into(x, y, z, out):
    """out <- J_l(r) of SO(3) for r = (x, y, z): d/dt exp(r) = [J_l(r) r']x exp(r), so the angular
    velocity (base frame) is w = J_l(r) r'."""
    t2 = x * x + y * y + z * z
    if t2 < 1e-8:
        a, b = 0.5 - t2 / 24.0, 1.0 / 6.0 - t2 / 120.0
    else:
        t = np.sqrt(t2)
        a, b = (1.0 - np.cos(t)) / t2, (t - np.sin(t)) / (t * t2)
    out[0, 0], out[0, 1], out[0, 2] = 1.0 - b * (y * y + z * z), b * x * y - a * z, b * x * z + a * y
    out[1, 0], out[1, 1], out[1, 2] = b * x * y + a * z, 1.0 - b * (x * x + z * z), b * y * z - a * x
    out[2, 0], out[2, 1], out[2, 2] = b * x * z - a * y, b * y * z + a * x, 1.0 - b * (x * x + y * y)
