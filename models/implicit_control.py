"""The joint controllers' torque law inside the implicit solve (Exudyn symbolic user function).

By default the Simulation samples the controller at the start of each step and holds its torque
over the step (zero-order hold, models/simulation.py).  That sampled loop is what limits the step
size: the tuned gains are stable up to a 2.05 ms hold (controller/asmpidf.py, tuned_gains), and
h = 2 ms lets the bucket joint run away.  With ``SolverSettings.controller_hold = "implicit"``
the same control law is instead evaluated by Exudyn at the end-of-step state inside every
Newton iteration, as a symbolic ``forceUserFunction`` of the ``ObjectKinematicTree`` (C++, no
Python in the iteration).  Only the slow parts stay sampled: the integral state and the
adaptive gains advance once per accepted step in Python (their ``advance``), and their values at
t_n are frozen into symbolic variables.  Per joint (Table 6 convention, q = phi + offset):

    tau     = t - t_n
    q_r     = q_r(t_n) + dq_r(t_n) tau + ddq_r(t_n) tau^2 / 2     (Taylor; error ~ jerk h^3/6)
    e, de   = q_r - q, dq_r - dq                                  (Eq. 9)
    I       = I_n + tau (e_n + e) / 2                              (trapezoid, as the ZOH law)
    s       = de + k1 e + k2 I                                     (Eq. 10)
    u       = kp e + ki I + kd de + G clip(s / s_range, -1, 1)     (Eq. 13, 14, 27)

clipped to the torque limit if there is one.  This is the controllers' ``torque`` (the
ASMPIDF, and the PID with k1 = k2 = G = 0) evaluated continuously instead of held, so both
holds converge to the same continuous-time law as h -> 0 (tests/test_optimised_paths.py).
The computed-torque baseline needs M(q) and h(q, dq) and keeps the zero-order hold.

One of the few modules that speak Exudyn's API.
"""
from __future__ import annotations

import exudyn as exu

from models.symbolic import record_user_function

esym = exu.symbolic

# per joint, set once a run: the sliding surface (k1, k2), the fuzzy layer and the torque limit
_CONSTANTS = ("k1", "k2", "fuzzy_gain", "s_range", "limit")
# set every accepted step, one symbolic 3-vector each (over the joints): one SetVector call a
# quantity instead of one SetValue a joint (~0.35 us a call either way)
_PER_STEP = ("q_r", "dq_r", "ddq_r", "e_n", "int_n", "kp", "ki", "kd")


class ImplicitJointControl:
    """Symbolic torque law of three joints on an ObjectKinematicTree (see module docstring)."""

    def __init__(self, offsets, limited: bool):
        self.offsets = tuple(float(o) for o in offsets)   # rad: q = phi + offset
        self.limited = bool(limited)
        self.t_n = esym.Real("t_n", 0.0)
        self.const = [{name: esym.Real(f"j{j}_{name}", 0.0) for name in _CONSTANTS}
                      for j in range(3)]
        self.step = {name: esym.Vector(name, [0.0] * 3) for name in _PER_STEP}
        self._keep = None
        self._constants_set = False

    def _torques(self, mbs, t, itemNumber, q, q_t):
        tau = esym.max(t - self.t_n, 0.0)
        v = self.step
        out = []
        for j in range(3):
            c = self.const[j]
            q_r = v["q_r"][j] + v["dq_r"][j] * tau + 0.5 * v["ddq_r"][j] * tau * tau
            dq_r = v["dq_r"][j] + v["ddq_r"][j] * tau
            e = q_r - (q[j] + self.offsets[j])
            de = dq_r - q_t[j]
            integral = v["int_n"][j] + 0.5 * tau * (v["e_n"][j] + e)
            s = de + c["k1"] * e + c["k2"] * integral
            fuzzy = c["fuzzy_gain"] * esym.max(-1.0, esym.min(1.0, s / c["s_range"]))
            u = v["kp"][j] * e + v["ki"][j] * integral + v["kd"][j] * de + fuzzy
            if self.limited:
                u = esym.max(-c["limit"], esym.min(c["limit"], u))
            out.append(u)
        return out

    def build(self, mbs, tree: int) -> None:
        """Set the law as the kinematic tree's force user function."""
        user_function, recorded = record_user_function(
            mbs, self._torques, tree, "forceUserFunction", [("q", 3), ("q_t", 3)], "StdVector")
        self._keep = (user_function, recorded)        # must live as long as the system
        mbs.SetObjectParameter(tree, "forceUserFunction", user_function)

    def set_state(self, t_n: float, law: dict, ref) -> None:
        """Freeze the law's state at the accepted time t_n (s): ``law`` from the controller's
        ``implicit_law()``, ``ref`` = (q_r, dq_r, ddq_r) at t_n."""
        self.t_n.SetValue(float(t_n))
        if not self._constants_set:
            # constants of both controllers (only kp, ki, kd adapt): set once a run
            limit = law["torque_limit"]
            for name, values in (("k1", law["k1"]), ("k2", law["k2"]),
                                 ("fuzzy_gain", law["fuzzy_gain"]), ("s_range", law["s_range"]),
                                 ("limit", (0.0, 0.0, 0.0) if limit is None else limit)):
                for j, c in enumerate(self.const):
                    c[name].SetValue(float(values[j]))
            self._constants_set = True
        v = self.step
        v["q_r"].SetVector(ref[0])
        v["dq_r"].SetVector(ref[1])
        v["ddq_r"].SetVector(ref[2])
        for name, key in (("e_n", "e"), ("int_n", "int_e"), ("kp", "kp"), ("ki", "ki"),
                          ("kd", "kd")):
            v[name].SetVector(law[key])
