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
import numpy as np

from models.symbolic import record_user_function

esym = exu.symbolic

_JOINT_VARIABLES = ("q_r", "dq_r", "ddq_r", "e_n", "int_n", "kp", "ki", "kd", "k1", "k2",
                    "fuzzy_gain", "s_range", "limit")


class ImplicitJointControl:
    """Symbolic torque law of three joints on an ObjectKinematicTree (see module docstring)."""

    def __init__(self, offsets, limited: bool):
        self.offsets = tuple(float(o) for o in offsets)   # rad: q = phi + offset
        self.limited = bool(limited)
        self.t_n = esym.Real("t_n", 0.0)
        self.var = [{name: esym.Real(f"j{j}_{name}", 0.0) for name in _JOINT_VARIABLES}
                    for j in range(3)]
        self._keep = None
        self._constants_set = False
        # the variables set every step, in the order of set_state's values
        self._per_step = [[v[name] for name in ("q_r", "dq_r", "ddq_r", "e_n", "int_n", "kp",
                                                "ki", "kd")] for v in self.var]

    def _torques(self, mbs, t, itemNumber, q, q_t):
        tau = esym.max(t - self.t_n, 0.0)
        out = []
        for j in range(3):
            v = self.var[j]
            q_r = v["q_r"] + v["dq_r"] * tau + 0.5 * v["ddq_r"] * tau * tau
            dq_r = v["dq_r"] + v["ddq_r"] * tau
            e = q_r - (q[j] + self.offsets[j])
            de = dq_r - q_t[j]
            integral = v["int_n"] + 0.5 * tau * (v["e_n"] + e)
            s = de + v["k1"] * e + v["k2"] * integral
            fuzzy = v["fuzzy_gain"] * esym.max(-1.0, esym.min(1.0, s / v["s_range"]))
            u = v["kp"] * e + v["ki"] * integral + v["kd"] * de + fuzzy
            if self.limited:
                u = esym.max(-v["limit"], esym.min(v["limit"], u))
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
            # the sliding surface (k1, k2), the fuzzy layer and the torque limit are constants
            # of both controllers (only kp, ki, kd adapt): set once a run, not every step
            limit = law["torque_limit"]
            for name, values in (("k1", law["k1"]), ("k2", law["k2"]),
                                 ("fuzzy_gain", law["fuzzy_gain"]), ("s_range", law["s_range"]),
                                 ("limit", (0.0, 0.0, 0.0) if limit is None else limit)):
                for j, v in enumerate(self.var):
                    v[name].SetValue(float(values[j]))
            self._constants_set = True
        values = [np.asarray(x, dtype=float).tolist()
                  for x in (*ref, law["e"], law["int_e"], law["kp"], law["ki"], law["kd"])]
        for j, variables in enumerate(self._per_step):
            for variable, value in zip(variables, values):
                variable.SetValue(value[j])
