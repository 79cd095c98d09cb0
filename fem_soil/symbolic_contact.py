"""The bucket-soil-rock contact law evaluated in C++: Exudyn symbolic user functions.

The force user function of fem_soil.coupling runs 3-4 times a step.  Written in Python it
cost ~0.8 ms a step (benchmarks/bench_performance.py, issue 7); it is now a compiled numba
kernel (fem_soil.kernels) and this module, the alternative, is slower (285 against 99 us a
step at 1 ms).  It writes the same law once as an Exudyn *symbolic* expression (``exudyn.symbolic``: an expression tree recorded
from Python and evaluated in C++), so that the Newton iterations never enter Python.  The
per-step frozen data (anchor, stiffness, resistance, modal shape) stay Python's job: they are
symbolic *variables* whose values the coupling's pre-step sets once per step.

Exudyn 1.13.6 crashes on symbolic vectors longer than 7 entries (tested: a named or indexed
``symbolic.Vector`` of 8 or more items aborts with "free(): invalid pointer"), and a symbolic
expression is a tree without shared subexpressions (the law written over the joint angles
printed to 160,000 characters and cost ~5 ms a step).  So the kinematics stay with Exudyn's
markers and the expression sees only the relative motion.  Per bucket contact point k:

* a massless point node u_k (``NodePoint2D``, reference 0): the displacement of the soil
  material point under the bucket point;
* a linear constraint u_k - Phi_k eta = 0 (``ObjectConnectorCoordinateVector`` with
  scalingMarker0 = I and scalingMarker1 = Phi_k: Exudyn's equation is X_0 q_0 - X_1 q_1 = 0,
  measured - the soil displacement then equals the Python path's), Phi_k (2 x n) updated once a
  step; its Lagrange multiplier carries the contact force to the modes as
  Phi_k^T (-F), which is the Python path's ``gen[3:] -= shape.T @ F``;
* an ``ObjectConnectorCartesianSpringDamper`` from u_k to the bucket point (a
  ``MarkerKinematicTreeRigid`` on the bucket link), whose symbolic spring-force user function
  is the contact law of fem_soil.contact (``cutting_edge`` or ``unilateral``, plus the rock at
  the edge) of r = x_k - u_k and v = dx_k/dt - du_k/dt (the connector's displacement and
  velocity).  Exudyn applies +f to the first marker (the soil) and -f to the second (the
  bucket), so the function returns -F.

The connectors' Jacobian is Exudyn's numerical one (in C++).  The law is the same arithmetic
as the Python path, so both give the same motion up to the Newton tolerance
(tests/test_optimised_paths.py).

This is one of the few modules that speak Exudyn's API (with models/excavator.py,
models/simulation.py and fem_soil/coupling.py).
"""
from __future__ import annotations

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

from fem_soil import kernels
from models.symbolic import record_user_function

esym = exu.symbolic

# names of the per-step variables of one contact point (values in SI units)
VARIABLES = ("anchor_x", "anchor_y",      # m: r at which the elastic soil force is zero
             "k00", "k01", "k10", "k11",  # N/m: contact stiffness K (edge law)
             "f_max",                     # N: soil resistance (0: no soil contact)
             "damping",                   # N s/m: contact damping of the edge law
             "fdir_x", "fdir_y",          # -: direction of the stored elastic force (or 0)
             "surface_y", "k_normal")     # m, N/m: elastic model's surface and stiffness
_TINY = 1e-12   # N: guards a division by a zero force norm (never taken: see _edge_law)


def _unilateral(pen, nx, ny, vx, vy, stiffness, damping, friction, v_reg):
    """fem_soil.contact.unilateral as an expression: force (fx, fy) on the bucket."""
    vn = nx * vx + ny * vy
    fn = stiffness * pen - damping * vn
    active = esym.IfThenElse(pen > 0.0, esym.IfThenElse(fn > 0.0, esym.Real(1.0),
                                                        esym.Real(0.0)), esym.Real(0.0))
    tx, ty = -ny, nx
    ft = -friction * fn * esym.tanh((tx * vx + ty * vy) / v_reg)
    return active * (fn * nx + ft * tx), active * (fn * ny + ft * ty)


class SymbolicContactPoint:
    """One bucket contact point (edge, mid outer surface or heel) evaluated in C++."""

    def __init__(self, index: int, reaction: str, settings, rock=None, n_modes: int = 10):
        self.index = index
        self.reaction = reaction
        self.settings = settings
        self.rock = rock if index == 0 else None
        self.n_modes = n_modes
        self.var = {name: esym.Real(f"p{index}_{name}", 0.0) for name in VARIABLES}
        self._keep = None

    # ---------------------------------------------------------------- the law, symbolically
    def _edge_law(self, rx, ry, vx, vy):
        """fem_soil.contact.cutting_edge (trial force, capped at f_max) + 'soil cannot pull'."""
        v = self.var
        dx, dy = rx - v["anchor_x"], ry - v["anchor_y"]
        fx = -(v["k00"] * dx + v["k01"] * dy) - v["damping"] * vx
        fy = -(v["k10"] * dx + v["k11"] * dy) - v["damping"] * vy
        norm = esym.sqrt(fx * fx + fy * fy)
        # f_max = 0 means no soil here: the scale is then 0 (or the trial force is 0)
        scale = esym.IfThenElse(norm > v["f_max"], v["f_max"] / esym.max(norm, _TINY),
                                esym.Real(1.0))
        pulls = (fx * v["fdir_x"] + fy * v["fdir_y"]) * scale < 0.0
        scale = esym.IfThenElse(pulls, esym.Real(0.0), scale)
        return scale * fx, scale * fy

    def _spring_force(self, mbs, t, itemNumber, displacement, velocity, stiffness, damping,
                      offset):
        s = self.settings
        rx, ry = displacement[0], displacement[1]
        wx, wy = velocity[0], velocity[1]
        if self.reaction == "elastic":
            v = self.var
            fx, fy = _unilateral(v["surface_y"] - ry, 0.0, 1.0, wx, wy, v["k_normal"],
                                 s.elastic_damping, s.soil_friction, s.friction_v_reg)
        else:
            fx, fy = self._edge_law(rx, ry, wx, wy)
        if self.rock is not None:
            cx, cy = (float(c) for c in self.rock.center)
            ex, ey = rx - cx, ry - cy
            dist = esym.sqrt(ex * ex + ey * ey)
            safe = esym.max(dist, 1e-9)
            gx, gy = _unilateral(float(self.rock.radius) - dist, ex / safe, ey / safe, wx, wy,
                                 float(self.rock.stiffness), float(self.rock.damping),
                                 s.rock_friction, s.friction_v_reg)
            fx, fy = fx + gx, fy + gy
        return [-fx, -fy, 0.0 * rx]

    # ---------------------------------------------------------------- Exudyn items
    def build(self, mbs, bucket_marker: int, modal_node: int):
        """Add u_k, its constraint to the modes and the contact connector to ``mbs``."""
        n = self.n_modes
        self.node = mbs.AddNode(eii.NodePoint2D(referenceCoordinates=[0.0, 0.0],
                                                initialCoordinates=[0.0, 0.0],
                                                initialVelocities=[0.0, 0.0],
                                                visualization=eii.VNodePoint2D(show=False)))
        m_u = mbs.AddMarker(eii.MarkerNodeCoordinates(nodeNumber=self.node))
        m_eta = mbs.AddMarker(eii.MarkerNodeCoordinates(nodeNumber=modal_node))
        self.constraint = mbs.AddObject(eii.ObjectConnectorCoordinateVector(
            markerNumbers=[m_u, m_eta], scalingMarker0=np.eye(2),
            scalingMarker1=np.zeros((2, n)), offset=[0.0, 0.0]))
        m_soil = mbs.AddMarker(eii.MarkerNodePosition(nodeNumber=self.node))
        self.object = mbs.AddObject(eii.ObjectConnectorCartesianSpringDamper(
            markerNumbers=[m_soil, bucket_marker],
            visualization=eii.VObjectConnectorCartesianSpringDamper(show=False)))
        user_function, keep = record_user_function(
            mbs, self._spring_force, self.object, "springForceUserFunction",
            [(name, 3) for name in ("displacement", "velocity", "stiffness", "damping",
                                    "offset")], "StdVector3D")
        self._keep = (user_function, keep)
        mbs.SetObjectParameter(self.object, "springForceUserFunction", user_function)
        self._mbs = mbs
        return self.object

    def set_frozen(self, row, shape) -> None:
        """Push one step's frozen data into the C++ law: ``row`` the point's row of the
        coupling's frozen array (columns fem_soil.kernels.FROZEN_FIELDS), ``shape`` its
        modal shape Phi_k (2 x n)."""
        v = self.var
        for name, value in zip(kernels.FROZEN_FIELDS, row):
            if name in v:
                v[name].SetValue(float(value))
        self._mbs.SetObjectParameter(self.constraint, "scalingMarker1", shape)
