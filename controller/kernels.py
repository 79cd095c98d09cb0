"""The ASMPIDF's per-step update compiled (numba): advance to the accepted state, then torque.

:meth:`controller.asmpidf.ASMPIDF.sample` calls :func:`asmpidf_sample` once per accepted step
(models/simulation.py); the plain numpy methods ``advance`` and ``torque`` of the same class
are the reference it is tested against (tests/test_optimised_paths.py, 1e-12).  Measured
(issue 7): ~31 us a step for advance + torque + implicit_law in numpy on (3,) arrays, nearly
all of it per-call overhead of small-array numpy; this kernel does the same arithmetic on
scalars.

Layouts (flat float64 arrays, built by ASMPIDF; joint j = 0, 1, 2 = boom, arm, bucket):

* state ``x`` (STATE_SIZE): t, e(3), de(3), int e(3), k(3 x 3: kp, ki, kd rows), s(3),
  u_pid(3), u_f(3), u_raw(3) at the last accepted sample;
* parameters ``p`` (PARAM_SIZE): k1(3), k2(3), b(3), eta(3 x 3), fuzzy_gain(3), s_range(3),
  k0(3 x 3), leakage(3), k_min(3 x 3), k_max(3 x 3), torque limit(3), has_limit.
"""
from __future__ import annotations

import numpy as np
from numba import njit

# state x
T, E, DE, INT, K, S, U_PID, U_F, U_RAW = 0, 1, 4, 7, 10, 19, 22, 25, 28
STATE_SIZE = 31
# parameters p
K1, K2, B, ETA, FUZZY_GAIN, S_RANGE, K0, LEAKAGE, K_MIN, K_MAX, LIMIT, HAS_LIMIT = (
    0, 3, 6, 9, 18, 21, 24, 33, 36, 45, 54, 57)
PARAM_SIZE = 58


@njit(cache=True)
def _sign(v):
    return (v > 0.0) - (v < 0.0)


@njit(cache=True)
def _store(x, p):
    """The signals at the stored sample: s (Eq. 10), u_pid (Eq. 14), u_f (Eq. 27), u_raw."""
    for j in range(3):
        e, de, integ = x[E + j], x[DE + j], x[INT + j]
        s = de + p[K1 + j] * e + p[K2 + j] * integ
        u_pid = x[K + j] * e + x[K + 3 + j] * integ + x[K + 6 + j] * de
        u_f = p[FUZZY_GAIN + j] * min(max(s / p[S_RANGE + j], -1.0), 1.0)
        x[S + j] = s
        x[U_PID + j] = u_pid
        x[U_F + j] = u_f
        x[U_RAW + j] = u_pid + u_f


@njit(cache=True)
def _advance(x, p, q, dq, q_r, dq_r, t, h):
    """ASMPIDF.advance: explicit-Euler gains (Eq. 24-26, leakage, box), trapezoidal integral,
    both frozen for a joint in windup; then the new sample is stored."""
    for j in range(3):
        e_new = q_r[j] - q[j]
        de_new = dq_r[j] - dq[j]
        e, integ, de = x[E + j], x[INT + j], x[DE + j]
        live = 1.0
        if p[HAS_LIMIT] > 0.0:
            u_raw, limit = x[U_RAW + j], p[LIMIT + j]
            if abs(u_raw) > limit and _sign(u_raw) == _sign(e):
                live = 0.0
        drive = abs(p[B + j]) * _sign(p[B + j]) * x[S + j]
        for g in range(3):                     # kp, ki, kd: Eq. 24, 25, 26
            regressor = e if g == 0 else (integ if g == 1 else de)
            i = 3 * g + j
            k = x[K + i]
            dk = p[ETA + i] * drive * regressor - p[LEAKAGE + j] * (k - p[K0 + i])
            x[K + i] = min(max(k + h * dk * live, p[K_MIN + i]), p[K_MAX + i])
        x[INT + j] = integ + h * 0.5 * (e + e_new) * live
        x[E + j] = e_new
        x[DE + j] = de_new
    x[T] = t
    _store(x, p)


@njit(cache=True)
def _torque(x, p, q, dq, q_r, dq_r, t, tau):
    """ASMPIDF.torque: u = u_pid + u_f at time t with the gains of the stored sample and the
    integral's trapezoidal increment up to t; saturated (Eq. 13, 14, 27)."""
    dt = max(t - x[T], 0.0)
    for j in range(3):
        e = q_r[j] - q[j]
        de = dq_r[j] - dq[j]
        integ = x[INT + j] + dt * 0.5 * (x[E + j] + e)
        s = de + p[K1 + j] * e + p[K2 + j] * integ
        u = x[K + j] * e + x[K + 3 + j] * integ + x[K + 6 + j] * de
        u += p[FUZZY_GAIN + j] * min(max(s / p[S_RANGE + j], -1.0), 1.0)
        if p[HAS_LIMIT] > 0.0:
            u = min(max(u, -p[LIMIT + j]), p[LIMIT + j])
        tau[j] = u


@njit(cache=True)
def asmpidf_sample(x, p, q, dq, q_r, dq_r, t, h, advance, tau):
    """One accepted sample: ``advance`` to (t, q, dq) after h s (when ``advance``), then the
    torque at t into ``tau`` (3,), N m.  x is updated in place."""
    if advance:
        _advance(x, p, q, dq, q_r, dq_r, t, h)
    _torque(x, p, q, dq, q_r, dq_r, t, tau)


_WARM = []


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel now, not inside a timed solve."""
    if _WARM:
        return
    _WARM.append(True)
    x, p, z = np.zeros(STATE_SIZE), np.ones(PARAM_SIZE), np.zeros(3)
    asmpidf_sample(x, p, z, z, z, z, 0.0, 0.0, True, np.zeros(3))
