"""Couples the reduced-order FE soil body to the excavator's links inside Exudyn.

The soil body is an ``ObjectGenericODE2`` on a NodeGenericODE2 of its Craig-Bampton modal
coordinates eta (mass-normalised fixed-interface modes, bottom face clamped): identity mass,
diag(omega^2) stiffness and diag(2 zeta omega) damping.  Its frame is the ground frame: a
clamped Craig-Bampton body never moves as a whole, so its reduced matrices are constant and it
pays for no floating-frame (FFRF) terms (EXUDYN_NOTES: ~10x cheaper than
ObjectFFRFreducedOrder).

The same object also lists the kinematic tree's joint node, so that one force user function
sees both the links (phi) and the soil (eta) and returns the contact's generalized forces on
both, f = G^T F with G = [J_point, -Phi_point] for each bucket contact point: the force F on
the bucket and -F on the soil material point are equal and opposite by construction (virtual
work).  An analytic Jacobian -(fODE2 G^T dF/dr G + fODE2_t G^T dF/dv G) is provided, so the
contact is implicit within each Newton iteration.

Contact points on the bucket (in the bucket link frame, models.excavator):
- the cutting **edge** (tip), across the bucket width (the FE patch spreads its force over the
  nodes within the width); its soil resistance is the FEE cutting force (fem_soil.cutting);
- the bucket's **outer surface** (its bottom plate from the edge back to the heel) at its
  middle and at the heel; pressed into soil each is bounded by the soil's bearing capacity
  on a strip of breadth ``heel_breadth`` across the width (Terzaghi, fem_soil.cutting).
The tip force sensor reports the resultant of all of these on the bucket (edge, outer
surface, rock): the paper's reaction force between bucket and soil body.
Each point's soil is elastic-perfectly-plastic (fem_soil.contact.cutting_edge): it loads with
the soil's stiffness at that point until its resistance is reached; then the soil fails.  The
stiffness is the FE body's: the modes deform through eta (the soil receives -Phi^T F), and the
residual flexibility R that the modes miss (EXUDYN_NOTES) sits in series with the contact
penalty, K = (I/k_c + R)^-1, so the static compliance at the point is exactly C_full + 1/k_c
(benchmarks/bench_soil_full_vs_reduced.py).  Failed material
is removed from the cut surface along the point's path (fem_soil.surface.CutSurface): at the
edge it goes into the bucket (collected, up to capacity), under the outer surface it is
pushed aside.
The soil never pulls: a point moving back out of its contact unloads to zero and separates.
The rock (fem_soil.obstacle) is a stiff unilateral penalty with friction at the edge.

Per-step frozen data (set in ``pre_step`` from the accepted state at t_n, cf. the notes'
"Phi_p and k_eff updated in a PreStep function"): each point's modal shape Phi_p (2 x n) and
stiffness K at its location, its resistance F_max, and its elastic state.

Reaction models: ``combined`` (default: all of the above), ``fee`` (the same, but the soil is
rigid-plastic: only the contact penalty, no FE compliance), ``elastic`` (the paper's contact
alone: the bucket presses into the uncut elastic body; nothing fails or is removed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

from fem_soil import contact

REACTION_MODELS = ("combined", "fee", "elastic")
# where the contact law runs inside Newton: "python" (default: the force and analytic-Jacobian
# user functions below) or "symbolic" (C++ expression trees, fem_soil.symbolic_contact, tested
# equal to it).  Measured (benchmarks/bench_performance.py, userfn): 526 us a step symbolic
# against 447 us Python - the symbolic law saves the Python calls inside Newton, but Exudyn
# differentiates its three connectors numerically (~120 us a step with the Jacobian renewed
# every step) - so the Python path stays the default.
CONTACT_BACKENDS = ("python", "symbolic")
SURFACE_EVERY = 0.05    # s between stored snapshots of the cut surface
_UP = np.array([0.0, 1.0])


@dataclass(frozen=True)
class ContactSettings:
    """Penalty, friction and geometry constants of the bucket-soil-rock contact (SI)."""
    # 1e8 N/m is ~30x the soil's own stiffness at the edge (E w ~ 3e6 N/m): the FE soil's
    # compliance dominates the series spring, the penalty only keeps it unilateral.
    penalty: float = 1e8                 # N/m
    heel_breadth: float = 0.05           # m, assumed strip of the outer surface in contact
    #                                      at each of its two contact points
    rock_friction: float = 0.5           # steel on granite, assumed
    soil_friction: float = 0.45          # tan(24 deg), steel on sand (elastic model only)
    friction_v_reg: float = 2e-3         # m/s, Coulomb regularisation speed
    elastic_damping: float = 2e3         # N s/m, elastic model's normal damping
    direction_time: float = 0.05         # s: low-pass time constant of the edge's motion
    #                                      direction that sets the FEE rake: a failure wedge
    #                                      forms over centimetres of travel, not per solver
    #                                      step, and an unfiltered direction lets the yield
    #                                      force jump with every velocity ripple
    cut_lookahead: float = 0.05          # m: intact surface searched this far either side
    max_rock_penetration: float = 0.02   # m: deeper is a failed run (physically impossible)
    contact_damping_ratio: float = 0.5   # -, of the soil contact spring with the bucket mass
    bucket_mass: float = 9.08            # kg, Table 1 (the mass on the contact spring)


def _inverse2(C: np.ndarray) -> np.ndarray:
    """Inverse of a 2x2 matrix in closed form (np.linalg.inv costs ~15 us a call)."""
    a, b, c, d = C[0, 0], C[0, 1], C[1, 0], C[1, 1]
    det = a * d - b * c
    return np.array([[d, -b], [-c, a]]) / det


class SoilCoupling:
    """The soil side of a Simulation: reduced FE body, cut surface, rock, reaction model."""

    def __init__(self, reduced, surface, material, width: float, reaction: str = "combined",
                 rock=None, cutting_force=None, bearing_pressure=None,
                 settings: ContactSettings | None = None, capacity: float = math.inf,
                 backend: str = "python"):
        if reaction not in REACTION_MODELS:
            raise ValueError(f"soil_model: {reaction!r} unknown (allowed: "
                             f"{', '.join(REACTION_MODELS)})")
        if backend not in CONTACT_BACKENDS:
            raise ValueError(f"contact_backend: {backend!r} unknown (allowed: "
                             f"{', '.join(CONTACT_BACKENDS)})")
        self.backend = backend
        self.reduced = reduced
        self.surface = surface
        self.material = material
        self.width = width
        self.reaction = reaction
        self.rock = rock
        self.cutting_force = cutting_force        # (edge, velocity, phi, depth, dt) -> N
        self.bearing_pressure = bearing_pressure  # depth -> Pa
        self.settings = settings if settings is not None else ContactSettings()
        self.capacity = capacity
        self.n_modes = len(reduced.omega)
        self.collected_volume = 0.0
        self.removed_volume = 0.0
        self.displaced_volume = 0.0
        self._failure = None
        self._frozen = None
        self._memo = None
        self._last = None
        self._delta = [np.zeros(2)] * 3
        self._v_filtered = np.zeros(2)
        self._t_last = None
        self.modal_history = []          # (t, eta) of every accepted step, for VTK export
        self.surface_history = []        # (t, heights) every SURFACE_EVERY s, for animation

    # ------------------------------------------------------------------ Exudyn construction
    def build(self, mbs, handles, model):
        """Add the modal soil body (sharing the links' node) to ``mbs``."""
        p = model.params
        n = self.n_modes
        self._lengths = p.lengths
        self._pivot = np.asarray(p.pivot, dtype=float)
        tip = np.asarray(handles.tip_local[:2], float)
        heel = np.asarray(handles.heel_local[:2], float)
        self._local = [tip, 0.5 * (tip + heel), heel]    # edge, mid outer surface, heel
        self._local_xy = [(float(a[0]), float(a[1])) for a in self._local]
        self._pivot_x, self._pivot_y = float(self._pivot[0]), float(self._pivot[1])
        if self.rock is not None:
            self._rock_center = tuple(float(c) for c in self.rock.center)
            self._rock_radius = float(self.rock.radius)
        self._node_links = handles.node
        self.modal_node = mbs.AddNode(eii.NodeGenericODE2(
            referenceCoordinates=[0.0] * n, initialCoordinates=[0.0] * n,
            initialCoordinates_t=[0.0] * n, numberOfODE2Coordinates=n))
        omega = np.asarray(self.reduced.omega, dtype=float)
        zeta = float(self.reduced.damping_ratio)
        size = 3 + n
        mass, stiff, damp = (np.zeros((size, size)) for _ in range(3))
        mass[3:, 3:] = np.eye(n)
        stiff[3:, 3:] = np.diag(omega ** 2)
        damp[3:, 3:] = np.diag(2.0 * zeta * omega)
        self._size = size
        self._mbs = mbs
        if self.backend == "symbolic":
            from fem_soil.symbolic_contact import SymbolicContactPoint
            self.soil_object = mbs.AddObject(eii.ObjectGenericODE2(
                nodeNumbers=[self.modal_node], massMatrix=mass[3:, 3:],
                stiffnessMatrix=stiff[3:, 3:], dampingMatrix=damp[3:, 3:],
                visualization=eii.VObjectGenericODE2(show=False)))
            self._compiled = [SymbolicContactPoint(k, self.reaction, self.settings, self.rock,
                                                   n_modes=n) for k in range(3)]
            mid = mbs.AddMarker(eii.MarkerKinematicTreeRigid(
                objectNumber=handles.tree, linkNumber=2,
                localPosition=[float(self._local[1][0]), float(self._local[1][1]), 0.0]))
            for point, marker in zip(self._compiled, (handles.tip_marker, mid,
                                                      handles.heel_marker)):
                point.build(mbs, marker, self.modal_node)
            return self.soil_object
        self._compiled = None
        self.soil_object = mbs.AddObject(eii.ObjectGenericODE2(
            nodeNumbers=[handles.node, self.modal_node], massMatrix=mass,
            stiffnessMatrix=stiff, dampingMatrix=damp,
            forceUserFunction=self._force_uf, jacobianUserFunction=self._jacobian_uf,
            visualization=eii.VObjectGenericODE2(show=False)))
        return self.soil_object

    # ------------------------------------------------------------------ kinematics (fast)
    def _points(self, phi):
        """Positions (2,) and Jacobians (2x3) of the contact points for joint rotations phi."""
        a1, a2, _ = self._lengths
        b1 = phi[0]
        b2 = b1 + phi[1]
        b3 = b2 + phi[2]
        c1, s1, c2, s2, c3, s3 = (math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2),
                                  math.cos(b3), math.sin(b3))
        ox = self._pivot[0] + a1 * c1 + a2 * c2
        oy = self._pivot[1] + a1 * s1 + a2 * s2
        d1x, d1y, d2x, d2y = -a1 * s1, a1 * c1, -a2 * s2, a2 * c2
        out = []
        for lx, ly in self._local:
            d3x, d3y = -lx * s3 - ly * c3, lx * c3 - ly * s3
            pos = np.array([ox + lx * c3 - ly * s3, oy + lx * s3 + ly * c3])
            jac = np.array([[d1x + d2x + d3x, d2x + d3x, d3x],
                            [d1y + d2y + d3y, d2y + d3y, d3y]])
            out.append((pos, jac))
        return out

    # ------------------------------------------------------------------ force laws
    def _kinematics(self, phi):
        """Per contact point (x, y, (dx/dphi_1..3), (dy/dphi_1..3)) as floats and tuples."""
        a1, a2, _ = self._lengths
        b1 = float(phi[0])
        b2 = b1 + float(phi[1])
        b3 = b2 + float(phi[2])
        c1, s1, c2, s2, c3, s3 = (math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2),
                                  math.cos(b3), math.sin(b3))
        ox = self._pivot_x + a1 * c1 + a2 * c2
        oy = self._pivot_y + a1 * s1 + a2 * s2
        d1x, d1y, d2x, d2y = -a1 * s1, a1 * c1, -a2 * s2, a2 * c2
        out = []
        for lx, ly in self._local_xy:
            d3x, d3y = -lx * s3 - ly * c3, lx * c3 - ly * s3
            out.append((ox + lx * c3 - ly * s3, oy + lx * s3 + ly * c3,
                        (d1x + d2x + d3x, d2x + d3x, d3x), (d1y + d2y + d3y, d2y + d3y, d3y)))
        return out

    def _evaluate(self, q, q_t, want_jacobian=False, want_info=True):
        """Forces on the bucket's contact points, generalized forces, optional Jacobian.

        Scalar arithmetic per point (fem_soil.contact's *_scalar laws) and one matrix product
        each for the soil displacements and the modal forces: this runs several times per
        Newton iteration.  Same results as :meth:`_evaluate_reference` to round-off.
        """
        fz = self._frozen
        pts = fz["points"]
        shapes = fz["shapes"]                               # (6, n): Phi of the 3 points
        u = (shapes @ q[3:]).tolist()
        ut = (shapes @ q_t[3:]).tolist()
        w0, w1, w2 = float(q_t[0]), float(q_t[1]), float(q_t[2])
        s = self.settings
        elastic = self.reaction == "elastic"
        forces = [0.0] * 6
        g0 = g1 = g2 = 0.0
        blocks = []
        info = dict(forces=[], soil_forces=[], r=[], slipping=[], rock_pen=0.0) \
            if want_info else None
        for k, (px, py, jx, jy) in enumerate(self._kinematics(q)):
            ax, ay, K4, f_max, damping, f_dir, surface_y, k_normal = fz["fast"][k]
            rx, ry = px - u[2 * k], py - u[2 * k + 1]       # point relative to the soil
            vx = jx[0] * w0 + jx[1] * w1 + jx[2] * w2 - ut[2 * k]
            vy = jy[0] * w0 + jy[1] * w1 + jy[2] * w2 - ut[2 * k + 1]
            if elastic:
                fx, fy, kr, kv = contact.unilateral_scalar(
                    surface_y - ry, 0.0, 1.0, vx, vy, k_normal, s.elastic_damping,
                    s.soil_friction, s.friction_v_reg)
                slipping = False
            else:
                fx, fy, kr, kv, slipping = contact.cutting_edge_scalar(
                    rx - ax, ry - ay, K4[0], K4[1], K4[2], K4[3], f_max, vx, vy, damping)
                if f_dir is not None and fx * f_dir[0] + fy * f_dir[1] < 0.0:
                    fx = fy = 0.0                           # the soil cannot pull
                    kr = kv = contact.ZERO4
                    slipping = False
            soil_fx, soil_fy = fx, fy
            if k == 0 and self.rock is not None:
                cx, cy = self._rock_center
                ex, ey = rx - cx, ry - cy
                dist = math.hypot(ex, ey)
                pen = self._rock_radius - dist
                if pen > 0.0:
                    nx, ny = (ex / dist, ey / dist) if dist > 0.0 else (0.0, 1.0)
                    if info is not None:
                        info["rock_pen"] = pen
                    gx, gy, gr, gv = contact.unilateral_scalar(
                        pen, nx, ny, vx, vy, pts[0]["k_rock"], pts[0]["c_rock"],
                        s.rock_friction, s.friction_v_reg)
                    fx, fy = fx + gx, fy + gy
                    kr = tuple(a + b for a, b in zip(kr, gr))
                    kv = tuple(a + b for a, b in zip(kv, gv))
            forces[2 * k], forces[2 * k + 1] = fx, fy
            g0 += jx[0] * fx + jy[0] * fy
            g1 += jx[1] * fx + jy[1] * fy
            g2 += jx[2] * fx + jy[2] * fy
            blocks.append((jx, jy, kr, kv))
            if info is not None:             # (x, y) tuples: numpy reads them as (2,)
                info["forces"].append((fx, fy))
                info["soil_forces"].append((soil_fx, soil_fy))
                info["r"].append((rx, ry))
                info["slipping"].append(slipping)
        gen = np.empty(self._size)
        gen[0], gen[1], gen[2] = g0, g1, g2
        gen[3:] = -(np.asarray(forces) @ shapes)
        self._blocks = blocks
        jac_r = jac_v = None
        if want_jacobian:
            jac_r, jac_v = self._assemble_jacobian(blocks, shapes)
        return gen, info, jac_r, jac_v

    def _assemble_jacobian(self, blocks, shapes):
        """G^T dF/dr G and G^T dF/dv G with G = [J_k, -Phi_k] stacked over the points."""
        G = np.zeros((6, self._size))
        A_r = np.zeros((6, 6))
        A_v = np.zeros((6, 6))
        for k, (jx, jy, kr, kv) in enumerate(blocks):
            G[2 * k, :3] = jx
            G[2 * k + 1, :3] = jy
            A_r[2 * k:2 * k + 2, 2 * k:2 * k + 2] = ((kr[0], kr[1]), (kr[2], kr[3]))
            A_v[2 * k:2 * k + 2, 2 * k:2 * k + 2] = ((kv[0], kv[1]), (kv[2], kv[3]))
        G[:, 3:] = -shapes
        return G.T @ A_r @ G, G.T @ A_v @ G

    def _evaluate_reference(self, q, q_t, want_jacobian=False):
        """:meth:`_evaluate` written plainly with the numpy laws of fem_soil.contact: the
        straightforward reference the scalar version is tested against (test_fem_soil)."""
        fz = self._frozen
        phi, eta = q[:3], q[3:]
        dphi, deta = q_t[:3], q_t[3:]
        gen = np.zeros(self._size)
        jac_r = np.zeros((self._size, self._size)) if want_jacobian else None
        jac_v = np.zeros((self._size, self._size)) if want_jacobian else None
        info = dict(forces=[], soil_forces=[], r=[], slipping=[], rock_pen=0.0)
        for k, (pos, jac) in enumerate(self._points(phi)):
            pt = fz["points"][k]
            shape = pt["phi"]
            r = pos - shape @ eta                  # point relative to the soil material
            v = jac @ dphi - shape @ deta
            force, k_r, k_v, slipping, soil_force = self._point_law(k, pt, r, v, info)
            info["forces"].append(force)
            info["soil_forces"].append(soil_force)
            info["r"].append(r)
            info["slipping"].append(slipping)
            if force[0] != 0.0 or force[1] != 0.0:
                gen[:3] += jac.T @ force
                gen[3:] -= shape.T @ force
            if want_jacobian and k_r is not None:
                g = np.hstack([jac, -shape])
                jac_r += g.T @ k_r @ g
                jac_v += g.T @ k_v @ g
        return gen, info, jac_r, jac_v

    def _point_law(self, k, pt, r, v, info):
        s = self.settings
        zero = np.zeros((2, 2))
        if self.reaction == "elastic":
            pen = pt["surface_y"] - r[1]
            force, k_r, k_v = contact.unilateral(pen, _UP, v, pt["k_normal"],
                                                 s.elastic_damping, s.soil_friction,
                                                 s.friction_v_reg)
            slipping = False
        else:
            force, k_r, k_v, slipping = contact.cutting_edge(
                pt["delta"], r - pt["r"], pt["K"], pt["f_max"], v, pt["damping"])
            if pt["f_dir"] is not None and force @ pt["f_dir"] < 0.0:
                force, k_r, k_v, slipping = np.zeros(2), zero, zero, False   # soil cannot pull
        soil_force = force
        if k == 0 and self.rock is not None:
            pen, normal = self.rock.penetration(r)
            if pen > 0.0:
                info["rock_pen"] = pen
                f_r, kr_r, kv_r = contact.unilateral(pen, normal, v, pt["k_rock"], pt["c_rock"],
                                                     s.rock_friction, s.friction_v_reg)
                force = force + f_r
                k_r = k_r + kr_r
                k_v = k_v + kv_r
        return force, k_r, k_v, slipping, soil_force

    def _evaluate_at(self, q, q_t, want_jacobian):
        """:meth:`_evaluate` remembered for the last state: Exudyn asks for the residual and
        the Jacobian at the same state at a step's start, and the step's acceptance
        (pre_step) reads the contact at the state of the last residual; each is then
        evaluated once.  The frozen data cannot change in between (they change only in
        pre_step, which clears the memory)."""
        last = self._memo
        if last is not None and np.array_equal(q, last[0]) and np.array_equal(q_t, last[1]):
            gen, info, jac_r, jac_v = last[2]
            if want_jacobian and jac_r is None:
                jac_r, jac_v = self._assemble_jacobian(last[3], self._frozen["shapes"])
                self._memo = (last[0], last[1], (gen, info, jac_r, jac_v), last[3])
            return gen, info, jac_r, jac_v
        out = self._evaluate(q, q_t, want_jacobian=want_jacobian)
        self._memo = (q.copy(), q_t.copy(), out, self._blocks)
        return out

    def _force_uf(self, mbs, t, item, q, q_t):
        if self._frozen is None:
            return np.zeros(self._size)
        return self._evaluate_at(np.asarray(q), np.asarray(q_t), False)[0]

    def _jacobian_uf(self, mbs, t, item, q, q_t, f_ode2, f_ode2_t):
        if self._frozen is None:
            return np.zeros((self._size, self._size))
        _, _, jac_r, jac_v = self._evaluate_at(np.asarray(q), np.asarray(q_t), True)
        return -(f_ode2 * jac_r + f_ode2_t * jac_v)

    # ------------------------------------------------------------------ per-step update
    def _state(self):
        mbs = self._mbs
        cv, ct = exu.OutputVariableType.Coordinates, exu.OutputVariableType.Coordinates_t
        q = np.concatenate([mbs.GetNodeOutput(self._node_links, cv),
                            mbs.GetNodeOutput(self.modal_node, cv)])
        q_t = np.concatenate([mbs.GetNodeOutput(self._node_links, ct),
                              mbs.GetNodeOutput(self.modal_node, ct)])
        return q, q_t

    def pre_step(self, t, q_joint, dq_joint):
        """Accept the last step (elastic states, failed soil) and freeze data for the next."""
        q, q_t = self._state()
        if self._frozen is not None:
            self._accept(self._evaluate_at(q, q_t, False)[1])
            self._accepted_f_max = sum(p["f_max"] for p in self._frozen["points"])
        self._memo = None                     # the frozen data change below
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        self.modal_history.append((t, q[3:].copy()))
        if not self.surface_history or t - self.surface_history[-1][0] >= SURFACE_EVERY - 1e-9:
            self.surface_history.append((t, self.surface.h.copy()))
        self._freeze(q, q_t, dt)

    def _accept(self, info):
        self._last = info
        if info["rock_pen"] > self.settings.max_rock_penetration:
            self._failure = (f"bucket tip penetrated the rock by {1e3 * info['rock_pen']:.1f} mm "
                             f"(bound {1e3 * self.settings.max_rock_penetration:.0f} mm)")
        if self.reaction == "elastic":
            return
        for k, pt in enumerate(self._frozen["points"]):
            soil_force = info["soil_forces"][k]
            if pt["f_max"] <= 0.0 or not np.any(soil_force):
                self._delta[k] = np.zeros(2)
                continue
            if info["slipping"][k]:
                # plastic: the elastic deformation is the one that carries the yield force
                self._delta[k] = -(pt["C"] @ soil_force)
                volume = self.surface.cut(pt["r"], info["r"][k])
                if k == 0:
                    self.removed_volume += volume
                    self.collected_volume = min(self.capacity, self.collected_volume + volume)
                else:
                    self.displaced_volume += volume
            else:
                self._delta[k] = pt["delta"] + info["r"][k] - pt["r"]

    def _freeze(self, q, q_t, dt=0.0):
        phi, eta = q[:3], q[3:]
        s = self.settings
        kin = self._kinematics(phi)
        shapes, residuals = self.reduced.shapes_and_residuals([p[0] for p in kin],
                                                              [p[1] for p in kin])  # (6, n)
        u = (shapes @ eta).tolist()
        ut = (shapes @ q_t[3:]).tolist()
        w0, w1, w2 = float(q_t[0]), float(q_t[1]), float(q_t[2])
        rs = [(px - u[2 * k], py - u[2 * k + 1]) for k, (px, py, _, _) in enumerate(kin)]
        # the intact surface either side of every point, read at once (depth_of_cut)
        la = s.cut_lookahead
        heights = self.surface.height(np.array([[rx - la, rx, rx + la] for rx, _ in rs]))
        soft = 1.0 / s.penalty
        points = []
        for k, (px, py, jx, jy) in enumerate(kin):
            shape, residual = shapes[2 * k:2 * k + 2], residuals[k]
            # only the residual flexibility goes in series: the modal part of the soil's
            # compliance is already there through eta, which -Phi^T F deforms
            C = np.eye(2) * soft if self.reaction == "fee" else np.eye(2) * soft + residual
            K = _inverse2(C)
            k00, k01, k10, k11 = float(K[0, 0]), float(K[0, 1]), float(K[1, 0]), float(K[1, 1])
            rx, ry = rs[k]
            r = np.array([rx, ry])
            depth = max(0.0, float(heights[k].max()) - ry)            # = depth_of_cut(r)
            f_max = 0.0
            if k == 0:
                v = np.array([jx[0] * w0 + jx[1] * w1 + jx[2] * w2 - ut[0],
                              jy[0] * w0 + jy[1] * w1 + jy[2] * w2 - ut[1]])
                a = min(1.0, dt / s.direction_time)
                self._v_filtered = self._v_filtered + a * (v - self._v_filtered)
            if self.reaction != "elastic" and depth > 0.0:
                if k == 0 and self.cutting_force is not None:
                    f_max = float(self.cutting_force(r, self._v_filtered, phi, depth, dt))
                elif k >= 1 and self.bearing_pressure is not None:
                    f_max = float(self.bearing_pressure(depth)) * self.width * s.heel_breadth
            delta = self._delta[k] if self._frozen is not None else np.zeros(2)
            dx, dy = float(delta[0]), float(delta[1])
            fx, fy = -(k00 * dx + k01 * dy), -(k10 * dx + k11 * dy)     # -K delta
            norm = math.hypot(fx, fy)
            surface_y = float(self.surface.initial_height) if self.reaction == "elastic" \
                else float(heights[k][1])                            # height(r[0])
            # contact damping: half of critical for the bucket's mass on the contact spring,
            # so the stick phase does not ring against the sampled controller
            damping = s.contact_damping_ratio * 2.0 * math.sqrt(k11 * s.bucket_mass)
            points.append(dict(phi=shape, K=K, C=C, r=r, depth=depth, f_max=f_max, delta=delta,
                               anchor=(rx - dx, ry - dy), K4=(k00, k01, k10, k11),
                               damping=damping,
                               f_dir=(fx / norm, fy / norm) if norm > 0 else None,
                               surface_y=surface_y, k_normal=k11,
                               k_rock=self.rock.stiffness if self.rock is not None else 0.0,
                               c_rock=self.rock.damping if self.rock is not None else 0.0,
                               u=np.array([u[2 * k], u[2 * k + 1]])))
        # the scalars the force evaluation reads, per point, in one tuple (no dict lookups
        # inside Newton)
        fast = [(p["anchor"][0], p["anchor"][1], p["K4"], p["f_max"], p["damping"], p["f_dir"],
                 p["surface_y"], p["k_normal"]) for p in points]
        self._frozen = dict(points=points, shapes=shapes, fast=fast)
        if self._compiled is not None:
            for point, pt in zip(self._compiled, points):
                point.set_frozen(pt)

    def depth_of_cut(self, point) -> float:
        """Depth of a point below the intact surface within the look-ahead on both sides (m)."""
        la = self.settings.cut_lookahead
        xs = np.array([point[0] - la, point[0], point[0] + la])
        return max(0.0, float(np.max(self.surface.height(xs))) - float(point[1]))

    # ------------------------------------------------------------------ outputs
    def cutting_resistance(self) -> float:
        """The soil resistance (N) that bounded the soil's force on the bucket in the step just
        accepted (FEE at the edge plus bearing under the outer surface): tip_force() without a
        rock cannot exceed it."""
        return float(getattr(self, "_accepted_f_max", 0.0))

    def tip_force(self) -> np.ndarray:
        """Resultant force (N) of soil and rock on the bucket (edge, outer surface, rock) at the
        last accepted state: the paper's bucket-soil reaction force."""
        return np.zeros(2) if self._last is None else np.sum(self._last["forces"], axis=0)

    def extra_series(self) -> dict:
        pts = (self._frozen or {}).get("points")
        last = self._last or {}
        heel = np.sum(last["forces"][1:], axis=0) if last else np.zeros(2)
        return dict(depth_of_cut=float(pts[0]["depth"]) if pts else 0.0,
                    cutting_resistance=float(pts[0]["f_max"]) if pts else 0.0,
                    heel_force=float(math.hypot(heel[0], heel[1])),   # outer surface
                    rock_penetration=float(last.get("rock_pen", 0.0)),
                    soil_displacement_y=float(pts[0]["u"][1]) if pts else 0.0,
                    collected_volume=float(self.collected_volume))

    def failure(self):
        return self._failure
