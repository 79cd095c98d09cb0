"""Bucket-soil-rock force laws (plain numpy, in the x-y digging plane).

Two laws act at a bucket point; each returns the force on the bucket F (N, shape (2,)) and
its derivatives with respect to the bucket point's position and velocity relative to the
soil (2x2 each), which the implicit solver uses as the contact Jacobian.

1. ``cutting_edge``: the soil ahead of the cutting edge is an elastic-perfectly-plastic
   element.  It loads elastically with the soil's stiffness at the edge (the FE soil's modes
   plus the contact penalty in series with the residual compliance R, K = (I/k_c + R)^-1, see
   fem_soil.coupling) until the force reaches the
   cutting resistance of the Fundamental Earthmoving Equation (fem_soil.cutting); then the soil
   fails and the edge cuts (a return mapping, like Coulomb friction's stick and slip).  The
   resistance opposes the edge's motion relative to the soil; the FEE's inclination of the
   passive force by the soil-tool friction angle is not kept (the magnitude is).
2. ``unilateral``: a penalty contact normal to a surface (the cut soil surface under the
   bucket's back, or a rock) with linear damping in compression and regularised Coulomb
   friction.  The damping never pulls (the normal force is clipped at zero).

Signs: ``dr`` and ``v`` are the bucket point's displacement and velocity *relative to the
soil*; the soil receives -F (equal and opposite), see fem_soil.coupling.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_I2 = np.eye(2)
_ZERO2 = np.zeros((2, 2))


@dataclass
class EdgeState:
    """Elastic deformation of the soil ahead of the edge at the start of a step (m, (2,))."""
    delta: np.ndarray

    @classmethod
    def unloaded(cls) -> "EdgeState":
        return cls(delta=np.zeros(2))


def cutting_edge(delta_n: np.ndarray, dr: np.ndarray, stiffness: np.ndarray, f_max: float,
                 velocity=None, damping: float = 0.0):
    """Elastic-plastic cutting resistance at the edge (return mapping).

    delta_n: elastic soil deformation at step start (m); dr: edge displacement relative to the
    soil since step start (m); stiffness: 2x2 (N/m); f_max: FEE cutting resistance (N, >= 0);
    velocity (m/s) and damping (N s/m): a viscous part in the trial force (the soil's contact
    damping; it is bounded by f_max like the elastic part).
    Returns (F on the bucket (N), dF/dr (N/m, 2x2), dF/dv (N s/m, 2x2), slipping: bool).
    Scalar arithmetic: this runs several times per Newton iteration.
    """
    if f_max <= 0.0:
        return np.zeros(2), _ZERO2, _ZERO2, False
    dx = delta_n[0] + dr[0]
    dy = delta_n[1] + dr[1]
    k00, k01, k10, k11 = stiffness[0, 0], stiffness[0, 1], stiffness[1, 0], stiffness[1, 1]
    fx = -(k00 * dx + k01 * dy)
    fy = -(k10 * dx + k11 * dy)
    if damping > 0.0 and velocity is not None:
        fx -= damping * velocity[0]
        fy -= damping * velocity[1]
    d_v = -damping * _I2
    norm = math.hypot(fx, fy)
    if norm <= f_max:
        return np.array([fx, fy]), -stiffness, d_v, False
    nx, ny = fx / norm, fy / norm
    scale = f_max / norm
    # consistent tangent of F = f_max n(f_trial): f_max/|f| (I - n n^T) d f_trial / d (r, v)
    proj = scale * np.array([[1.0 - nx * nx, -nx * ny], [-nx * ny, 1.0 - ny * ny]])
    return np.array([scale * fx, scale * fy]), -(proj @ stiffness), proj @ d_v, True


def unilateral(penetration: float, normal: np.ndarray, velocity: np.ndarray, stiffness: float,
               damping: float, friction: float, v_reg: float = 1e-3):
    """Penalty contact along ``normal`` (unit, pointing out of the obstacle into the bucket side).

    penetration: overlap (m, > 0 in contact); velocity: bucket point relative to the surface
    (m/s); stiffness (N/m), damping (N s/m), friction coefficient (-), v_reg (m/s) the
    regularisation speed of Coulomb friction.  Returns (F (N), dF/dr (N/m), dF/dv (N s/m)),
    r being the bucket point position (d penetration / dr = -normal).
    """
    if penetration <= 0.0:
        return np.zeros(2), _ZERO2, _ZERO2
    vn = float(normal @ velocity)
    fn = stiffness * penetration - damping * vn
    if fn <= 0.0:
        return np.zeros(2), _ZERO2, _ZERO2
    dfn_dr = -stiffness * normal          # d fn / d r
    dfn_dv = -damping * normal
    tangent = np.array([-normal[1], normal[0]])
    vt = float(tangent @ velocity)
    sat = math.tanh(vt / v_reg)
    ft = -friction * fn * sat
    force = fn * normal + ft * tangent
    tt = np.outer(tangent, tangent)
    d_r = np.outer(normal, dfn_dr) - friction * sat * np.outer(tangent, dfn_dr)
    dsat = (1.0 - sat * sat) / v_reg
    d_v = np.outer(normal, dfn_dv) - friction * sat * np.outer(tangent, dfn_dv) \
        - friction * fn * dsat * tt
    return force, d_r, d_v


# The compiled forms of both laws that run inside Newton are fem_soil.kernels'
# cutting_edge_law and unilateral_law (tests/test_optimised_paths.py checks them against these).
