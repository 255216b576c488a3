"""Vector helpers of the IK: unit vectors, projections normal to the tool axis, rolls about it."""

from __future__ import annotations

import math

import numpy as np


def normalize(v: np.ndarray) -> np.ndarray:
    """Unit vector(s) along the last axis of ``v`` [-]."""
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def project_normal(x: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Project direction(s) ``x`` onto the planes normal to ``axes`` (n, 3) and normalise."""
    p = x - np.sum(x * axes, axis=-1, keepdims=True) * axes
    return normalize(p)


def reference_x(axis: np.ndarray) -> np.ndarray:
    """Roll-zero direction normal to a tool axis: world -z projected, else world x [-]."""
    for ref in (np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.0])):
        p = ref - ref.dot(axis) * axis
        if np.linalg.norm(p) > 0.2:
            return p / np.linalg.norm(p)
    raise AssertionError("unreachable")


def rotate_about(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues rotation of ``v`` about the unit ``axis`` by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * axis.dot(v) * (1 - c)


def signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Signed angle from ``a`` to ``b`` about ``axis`` (rows) [rad]."""
    return np.arctan2(np.sum(np.cross(a, b) * axis, axis=-1), np.sum(a * b, axis=-1))
