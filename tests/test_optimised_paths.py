"""Optimised paths against the straightforward ones (issue 7).

1. The compiled kernels (fem_soil.kernels: contact laws, the coupling's force / Jacobian
   evaluation, its per-step frozen data and patch interpolation; the cut surface's profile
   update; the FEE failure-angle search; controller.kernels: the ASMPIDF's per-step update)
   against the numpy laws, SoilCoupling's _evaluate_reference, the per-point numpy functions
   and the ASMPIDF's advance and torque methods.
2. The contact law in C++ (Exudyn symbolic user functions) against the default Python path.

On 2.: 
Both evaluate the same contact law (fem_soil.contact) on the same frozen per-step data; they
differ in where it runs and in the structure that carries the soil displacement (a Python
function over joints + modes, or a massless point tied to the modes by a linear constraint,
fem_soil.symbolic_contact) and in the Jacobian (analytic or Exudyn's numerical one).  Each
solves its Newton iteration to the relative tolerance 1e-6 (SolverSettings), so the two runs
differ by what that tolerance leaves, carried along the dig by the elastic-plastic soil's
memory.  Measured on the coarse mesh used here: scenario 1 peak force 2.1e-6 relative,
joints 1.9e-7 rad, soil deflection 9e-5 of its peak; scenario 3 (clay) to 3.5 s 2.4e-5,
2.6e-6 rad and 3.2e-4.  (Default mesh, whole runs: scenario 1 2.4e-6 and 1.8e-7 rad;
scenario 3 1.2e-5 and 1.9e-4 rad; scenario 5, rock, 1.6e-3 and 6.8e-4 rad.)  The tolerances
below are 4-10x the measured differences: a wrong sign, a missing contact point or a missed
yield changes the peak by percent and the joints by 1e-2 rad.
"""
from __future__ import annotations

import numpy as np
import pytest

from fem_soil import contact, kernels
from fem_soil.coupling import SoilCoupling
from models.scenario import paper_scenario
from models.simulation import SolverSettings
from studies.run import RunConfig, run_scenario

COARSE_MESH = (("h_fine", 0.1), ("h_coarse", 0.3))


def test_compiled_laws_equal_numpy_laws():
    # Random stiff states across stick, slip, separation and no soil (f_max = 0), and penalty
    # contacts in and out of compression; the two forms do the same arithmetic in another
    # order, so they agree to round-off: 1e-12 of the force / stiffness scale.
    rng = np.random.default_rng(7)
    slips = 0
    for i in range(3000):
        A = rng.normal(size=(2, 2)) * 1e3
        K = A @ A.T + 1e5 * np.eye(2)
        d, dr, v = rng.normal(size=2) * 1e-3, rng.normal(size=2) * 1e-3, rng.normal(size=2)
        f_max = abs(rng.normal()) * 2e3 if i % 5 else 0.0
        c = abs(rng.normal()) * 1e3
        F, kr, kv, slip = contact.cutting_edge(d, dr, K, f_max, v, c)
        fx, fy, *kr2, slip2 = kernels.cutting_edge_law(
            d[0] + dr[0], d[1] + dr[1], K[0, 0], K[0, 1], K[1, 0], K[1, 1], f_max, v[0], v[1], c)
        kr2, kv2 = kr2[:4], kr2[4:]
        assert slip == slip2
        slips += slip
        assert np.abs(F - (fx, fy)).max() <= 1e-12 * max(1.0, np.abs(F).max())
        assert np.abs(kr - np.reshape(kr2, (2, 2))).max() <= 1e-12 * np.abs(K).max()
        assert np.abs(kv - np.reshape(kv2, (2, 2))).max() <= 1e-12 * max(1.0, c)
        pen, n = rng.normal() * 1e-3, rng.normal(size=2)
        n /= np.linalg.norm(n)
        F, kr, kv = contact.unilateral(pen, n, v, 1e8, 2e3, 0.5, 2e-3)
        fx, fy, *kr2 = kernels.unilateral_law(pen, n[0], n[1], v[0], v[1], 1e8, 2e3, 0.5, 2e-3)
        kr2, kv2 = kr2[:4], kr2[4:]
        assert np.abs(F - (fx, fy)).max() <= 1e-12 * max(1.0, np.abs(F).max())
        assert np.abs(kr - np.reshape(kr2, (2, 2))).max() <= 1e-12 * 1e8
        assert np.abs(kv - np.reshape(kv2, (2, 2))).max() <= 1e-12 * max(1.0, np.abs(kv).max())
    assert 100 < slips < 2400          # both branches were exercised


def _frozen_reference(coupling, q):
    """The per-step frozen data of SoilCoupling._freeze computed plainly from the public
    per-point functions (numpy kinematics, ReducedSoil.shape_and_residual, np.linalg.inv,
    CutSurface.height), for the accepted state q = (phi, eta)."""
    s = coupling.settings
    fz = coupling._frozen
    out = []
    for k, (pos, _) in enumerate(coupling._points(q[:3])):
        shape, residual = coupling.reduced.shape_and_residual(*pos)
        C = np.eye(2) / s.penalty + (0.0 if coupling.reaction == "fee" else residual)
        K = np.linalg.inv(C)
        r = pos - shape @ q[3:]
        delta = fz["deltas"][k]
        stored = -K @ delta
        out.append(dict(shape=shape, C=C, K=K, r=r, anchor=r - delta,
                        damping=s.contact_damping_ratio * 2 * np.sqrt(K[1, 1] * s.bucket_mass),
                        f_dir=stored / np.linalg.norm(stored) if np.any(stored) else np.zeros(2),
                        depth=_depth_reference(coupling, r)))
    return out


def _depth_reference(coupling, r):
    """Depth (m) of point r below the intact surface within the look-ahead either side, with
    numpy's interpolation (CutSurface.height); SoilCoupling.depth_of_cut is compiled."""
    la = coupling.settings.cut_lookahead
    heights = coupling.surface.height(np.array([r[0] - la, r[0], r[0] + la]))
    return max(0.0, float(heights.max()) - float(r[1]))


def _check_frozen(coupling, q):
    fz = coupling._frozen
    col = kernels.COLUMN
    for k, ref in enumerate(_frozen_reference(coupling, q)):
        row = fz["array"][k]
        for got, want in ((fz["shapes"][2 * k:2 * k + 2], ref["shape"]),
                          (fz["compliance"][k], ref["C"]),
                          (row[col["k00"]:col["k11"] + 1], ref["K"].ravel()),
                          (fz["relative"][k], ref["r"]),
                          (row[[col["anchor_x"], col["anchor_y"]]], ref["anchor"]),
                          (row[col["damping"]], ref["damping"]),
                          (row[[col["fdir_x"], col["fdir_y"]]], ref["f_dir"]),
                          (fz["depth"][k], ref["depth"]),
                          (coupling.depth_of_cut(ref["r"]), ref["depth"])):
            assert np.abs(np.asarray(got) - want).max() <= 1e-10 * max(np.abs(want).max(), 1e-9)


@pytest.mark.parametrize("number, soil_model", [(5, "combined"), (3, "elastic"), (3, "fee")])
def test_compiled_evaluation_equals_reference(shared_cache, monkeypatch, number, soil_model):
    # During a real dig (rock in scenario 5; the elastic and rigid-plastic models in 3), at
    # every 20th accepted step and at perturbed states around it: generalized force, both
    # Jacobians and the contact forces of the compiled evaluation against the numpy reference,
    # 1e-10 of their scale (measured 2.4e-12); and the step's frozen data against their
    # straightforward numpy form (_frozen_reference below), 1e-10 relative per quantity (the
    # same arithmetic in another order; a wrong column, sign or compliance is O(1)).
    rng = np.random.default_rng(3)
    checked = {"n": 0, "rock": 0}
    original = SoilCoupling.pre_step

    def pre_step(self, t, q, dq, coordinates=None):
        original(self, t, q, dq, coordinates)
        if self._frozen is None or rng.random() > 0.05:
            return
        q0, qt0 = self._state()
        _check_frozen(self, q0)
        scale = np.r_[[1e-3] * 3, [1e-4] * (q0.size - 3)]
        for _ in range(2):
            x, xt = q0 + rng.normal(size=q0.size) * scale, qt0 + rng.normal(size=q0.size) * 0.05
            fast = self._evaluate(x, xt, want_jacobian=True)
            ref = self._evaluate_reference(x, xt, want_jacobian=True)
            for a, b in ((fast[0], ref[0]), (fast[2], ref[2]), (fast[3], ref[3])):
                assert np.abs(a - b).max() <= 1e-10 * max(1.0, np.abs(b).max())
            fa, fb = np.array(fast[1]["forces"]), np.array(ref[1]["forces"])
            assert np.abs(fa - fb).max() <= 1e-10 * max(1.0, np.abs(fb).max())
            assert fast[1]["slipping"] == ref[1]["slipping"]
            assert fast[1]["rock_pen"] == pytest.approx(ref[1]["rock_pen"], rel=1e-12, abs=0)
            checked["rock"] += ref[1]["rock_pen"] > 0
            # the user functions Exudyn calls: the contact plus the hosted joint law (the
            # implicit hold's), on the joints only; the same sums, to round-off
            law = self._joint_law
            assert law is not None
            t_eval = t + 0.5e-3
            gen = np.array(self._force_uf(None, t_eval, 0, x.tolist(), xt.tolist()))
            want = fast[0].copy()
            want[:3] += law.torques(t_eval, x[:3], xt[:3])
            assert np.abs(gen - want).max() <= 1e-10 * max(1.0, np.abs(want).max())
            jac = np.array(self._jacobian_uf(None, t_eval, 0, x.tolist(), xt.tolist(), 0.7, 0.3))
            want = -(0.7 * fast[2] + 0.3 * fast[3])
            law_part = np.zeros((3, 3))
            law.add_jacobian(x[:3], xt[:3], t_eval, 0.7, 0.3, law_part)
            want[:3, :3] += law_part
            assert np.abs(jac - want).max() <= 1e-10 * max(1.0, np.abs(want).max())
        checked["n"] += 1

    monkeypatch.setattr(SoilCoupling, "pre_step", pre_step)
    cfg = RunConfig(mesh_overrides=COARSE_MESH, soil_model=soil_model,
                    solver=SolverSettings(end_time=6.0, step_size=1e-3))
    run_scenario(paper_scenario(number), cfg)
    assert checked["n"] > 100
    if number == 5:
        assert checked["rock"] > 0       # the rock contact branch was compared too


def test_vectorised_patch_interpolation_equals_per_point(shared_cache):
    # ReducedSoil.shapes_and_residuals (the coupling's per-step call for its three points)
    # against shape_and_residual point by point, inside the patch grid, on its lines and
    # clamped outside it; the same sums in another order: 1e-12 of their scale.
    from fem_soil import cache
    from fem_soil.mesh import SoilBlockSpec
    from models.parameters import soil as soil_by_name
    spec = SoilBlockSpec(h_fine=0.1, h_coarse=0.3)
    reduced = cache.reduced_soil(spec, soil_by_name("sand"), n_modes=10)
    rng = np.random.default_rng(5)
    xs = np.r_[rng.uniform(spec.x_min - 0.2, spec.x_max + 0.2, 40), reduced.xs_patch[:3]]
    ys = np.r_[rng.uniform(-1.2, 0.1, 40), reduced.ys_patch[:3]]
    phi, residual = reduced.shapes_and_residuals(xs, ys)
    phi_c, residual_c = np.empty_like(phi), np.empty_like(residual)
    reduced.shapes_and_residuals_into(xs, ys, phi_c, residual_c)        # compiled
    assert np.abs(phi_c - phi).max() <= 1e-12 * np.abs(phi).max()
    assert np.abs(residual_c - residual).max() <= 1e-12 * np.abs(residual).max()
    for k, (x, y) in enumerate(zip(xs, ys)):
        phi_k, residual_k = reduced.shape_and_residual(x, y)
        assert np.abs(phi[2 * k:2 * k + 2] - phi_k).max() <= 1e-12 * np.abs(phi_k).max()
        assert np.abs(residual[k] - residual_k).max() <= 1e-12 * np.abs(residual_k).max()


def test_tabulated_reference_equals_evaluate():
    # The Simulation reads the reference at the nominal step times from one evaluate_many
    # call; at those times it must be evaluate(t) itself for every segment and the holds
    # before and after (the same polynomial arithmetic on arrays: 1e-12 rad, rad/s, rad/s^2).
    from studies.run import build_trajectory
    from models.parameters import ExcavatorParameters
    for number in (1, 3, 5):
        trajectory = build_trajectory(paper_scenario(number), ExcavatorParameters())
        ts = np.arange(int(round((trajectory.t_end + 0.5) / 4e-3)) + 1) * 4e-3
        table = trajectory.evaluate_many(ts)
        for k, t in enumerate(ts):
            for got, want in zip((table[0][k], table[1][k], table[2][k]), trajectory.evaluate(t)):
                assert np.abs(got - want).max() <= 1e-12


def test_vectorised_tip_motion_equals_kinematics():
    # The Simulation's log computes tip position and velocity for all samples after the run
    # (controller.kinematics.tip_motion); per sample they must be forward(q) and
    # tip_jacobian(q) @ dq, to round-off (1e-12 m, m/s).
    from controller.kinematics import forward, tip_jacobian, tip_motion
    from models.parameters import ExcavatorParameters
    rng = np.random.default_rng(11)
    params = ExcavatorParameters()
    q = rng.uniform([-0.5, 0.5, 0.5], [1.2, 2.8, 2.8], size=(500, 3))
    dq = rng.normal(size=(500, 3))
    tip, velocity = tip_motion(q, dq, params)
    for k in range(len(q)):
        assert np.abs(tip[k] - forward(q[k], params)[0]).max() <= 1e-12
        assert np.abs(velocity[k] - tip_jacobian(q[k], params) @ dq[k]).max() <= 1e-12


@pytest.mark.parametrize("adaptation, limit", [("tuned", None), ("tuned", 2000.0),
                                               ("paper", 2000.0)])
def test_compiled_controller_sample_equals_advance_and_torque(adaptation, limit):
    # ASMPIDF.sample (controller/kernels.py) against advance() + torque() in numpy, over 400
    # samples with random states: gains moving, hitting the box (tuned) or unbounded (the
    # paper's law), the torque limit saturating and freezing integral and gains (windup).
    # The same arithmetic on the same doubles: equal to 1e-12 of the state's scale.
    from controller.asmpidf import ASMPIDF, PAPER_LAW, tuned_adaptation, tuned_gains
    law = tuned_adaptation() if adaptation == "tuned" else PAPER_LAW
    compiled, plain = (ASMPIDF(tuned_gains(), torque_limit=limit, adaptation=law)
                       for _ in range(2))
    rng = np.random.default_rng(7)
    q0 = np.array([0.5, 2.0, 2.5])
    for c in (compiled, plain):
        c.reset(0.0, q0, np.zeros(3))
    t, saturated, windup, kp_max = 0.0, 0, 0, np.zeros(3)
    for i in range(400):
        h = rng.uniform(1e-4, 8e-3)
        t += h
        q, dq = q0 + rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.3
        ref = (q0 + 0.01 * np.sin(t), np.full(3, 0.01 * np.cos(t)), np.zeros(3))
        windup += int(np.any(plain.signals()["u"] != plain._u_raw))
        tau = compiled.sample(t, q, dq, ref, h if i else None).copy()
        if i:
            plain.advance(t, q, dq, ref, h)
        expected = plain.torque(t, q, dq, ref)
        assert np.abs(tau - expected).max() <= 1e-12 * np.abs(expected).max()
        assert np.abs(compiled._x - plain._x).max() <= 1e-12 * np.abs(plain._x).max()
        later = t + 0.5 * h            # torque() between samples: the integral's increment
        assert np.allclose(compiled.torque(later, q, dq, ref), plain.torque(later, q, dq, ref),
                           rtol=0.0, atol=1e-12 * np.abs(expected).max())
        saturated += int(limit is not None and np.abs(expected).max() >= limit)
        kp_max = np.maximum(kp_max, plain._k[0] / plain.k0[0])
    if limit is not None:      # the limit branch was exercised, with and without windup
        assert saturated > 10 and windup > 10
    if adaptation == "tuned":  # the gains moved, inside the box's 1.5 x k0 (reached it
        #                        when no windup froze them)
        assert 1.1 < kp_max.max() <= 1.5
        assert limit is not None or kp_max.max() == 1.5
    else:                      # unbounded: kp went beyond that box
        assert kp_max.max() > 1.5
    with pytest.raises(ValueError, match="h = "):
        compiled.sample(t, q0, np.zeros(3), ref, -1.0)


def test_copied_controller_goes_on_like_the_original():
    # The ASMPIDF's state is one array with named views into it; a deep copy or a pickle
    # must carry the views along (made anew) so that the copy's compiled samples, its
    # implicit law and its signals all see one state.  Same samples, same arithmetic: equal.
    import copy
    import pickle

    from controller import kernels as ck
    from controller.asmpidf import ASMPIDF
    original = ASMPIDF(torque_limit=2000.0)
    q0 = np.array([0.5, 2.0, 2.5])
    original.reset(0.0, q0, np.zeros(3))
    rng = np.random.default_rng(5)
    samples = [(0.008 * (i + 1), q0 + rng.normal(size=3) * 0.02, rng.normal(size=3) * 0.3)
               for i in range(60)]
    ref = (q0 + 0.01, np.zeros(3), np.zeros(3))
    for t, q, dq in samples[:20]:
        original.sample(t, q, dq, ref, 0.008 if t > 0.008 else None)
    copies = [copy.deepcopy(original), pickle.loads(pickle.dumps(original))]
    for c in [original, *copies]:
        for t, q, dq in samples[20:]:
            c.sample(t, q, dq, ref, 0.008)
    for c in copies:
        assert np.array_equal(c._x, original._x)
        law, signals = c.implicit_law(), c.signals()
        assert np.array_equal(law["int_e"], original._x[ck.INT:ck.INT + 3])
        assert np.array_equal(signals["kp"], original.signals()["kp"])
        assert not np.array_equal(signals["kp"], c.k0[0])       # the gains had moved


@pytest.mark.parametrize("name, limit", [("asmpidf", None), ("asmpidf", 3000.0),
                                         ("pid", None)])
def test_implicit_torque_law_equals_controller_torque(name, limit):
    # The law the implicit hold evaluates inside Newton (models/implicit_control, compiled)
    # against the controller's own torque() at the same state, after a few samples have moved
    # the integral and the adaptive gains: the same arithmetic, equal to 1e-12.  Its analytic
    # Jacobian against central differences of the law (steps 1e-7 rad, 1e-6 rad/s: the
    # truncation error of a law quadratic in tau is nil, round-off ~1e-9 relative; 1e-6
    # allowed), in and out of the fuzzy layer and, with a limit, saturated (zero slope).
    from controller.factory import make_controller
    from models.implicit_control import ImplicitJointControl
    q0 = np.array([0.4, 1.9, 2.5])
    offsets = np.array([0.0, np.pi, np.pi])
    controller = make_controller(name, torque_limit=limit)
    controller.reset(0.0, q0, np.zeros(3))
    rng = np.random.default_rng(2)
    ref = (q0 + 0.01, np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.1, -0.4]))
    t = 0.0
    for _ in range(5):
        t += 1e-3
        controller.advance(t, q0 + rng.normal(size=3) * 1e-3, rng.normal(size=3) * 1e-2, ref,
                           1e-3)
    law = ImplicitJointControl(offsets, limit is not None)
    law.set_state(t, controller.implicit_law(), ref)
    saturated = 0
    for tau in (0.0, 3e-4, 2e-3, 4e-3, 8e-3):
        for spread in (2e-3, 2e-2):
            q, dq = q0 + rng.normal(size=3) * spread, rng.normal(size=3) * 25 * spread
            compiled = law.torques(t + tau, q - offsets, dq)
            q_r = ref[0] + ref[1] * tau + 0.5 * ref[2] * tau ** 2
            python = controller.torque(t + tau, q, dq, (q_r, ref[1] + ref[2] * tau, ref[2]))
            assert np.abs(compiled - python).max() <= 1e-12 * np.abs(python).max()
            if limit is not None:
                assert np.abs(compiled).max() <= limit
                saturated += int(np.abs(compiled).max() == limit)
            fr, fv = 0.7, 0.3
            jac = np.zeros((3, 3))
            law.add_jacobian(q - offsets, dq, t + tau, fr, fv, jac)
            numeric = np.zeros((3, 3))
            for k in range(3):
                for factor, dx, on_rate in ((fr, 1e-7, False), (fv, 1e-6, True)):
                    d = np.zeros(3)
                    d[k] = dx
                    qa, qb = (q - offsets, q - offsets) if on_rate else (q - offsets + d,
                                                                         q - offsets - d)
                    va, vb = (dq + d, dq - d) if on_rate else (dq, dq)
                    numeric[:, k] -= factor * (law.torques(t + tau, qa, va)
                                               - law.torques(t + tau, qb, vb)) / (2 * dx)
            assert np.allclose(jac, numeric, rtol=1e-6,
                               atol=1e-6 * np.abs(numeric).max())
    if limit is not None:
        assert saturated > 0


def test_implicit_hold_converges_to_the_zero_order_hold(shared_cache):
    # Both holds discretise the same continuous law, the zero-order hold with a first-order
    # error (its half-step delay).  In free air their joint paths differ by 5.4e-5 rad at
    # h = 1 ms and 2.6e-5 rad at 0.5 ms (measured): the difference halves with h (ratio
    # 1.7-2.3 allowed) and stays below 4e-5 rad at 0.5 ms.  The computed-torque baseline has
    # no implicit law and is refused.
    diff = {}
    for h in (1e-3, 5e-4):
        runs = {}
        for hold in ("zoh", "implicit"):
            cfg = RunConfig(soil_model="none", solver=SolverSettings(step_size=h,
                                                                      controller_hold=hold))
            runs[hold] = run_scenario(paper_scenario(1), cfg)
            assert runs[hold].success, runs[hold].message
        diff[h] = np.abs(runs["zoh"].q - runs["implicit"].q).max()
    assert diff[5e-4] <= 4e-5
    assert 1.7 <= diff[1e-3] / diff[5e-4] <= 2.3
    cfg = RunConfig(soil_model="none", controller="computed-torque",
                    solver=SolverSettings(controller_hold="implicit"))
    with pytest.raises(ValueError, match="controller_hold"):
        run_scenario(paper_scenario(1), cfg)


def _pair(number, soil, end_time):
    out = {}
    for backend in ("python", "symbolic"):
        # the settings the tolerances below were measured with (zero-order hold, 1 ms)
        cfg = RunConfig(mesh_overrides=COARSE_MESH, contact_backend=backend,
                        solver=SolverSettings(end_time=end_time, step_size=1e-3,
                                              controller_hold="zoh"))
        out[backend] = run_scenario(paper_scenario(number, soil), cfg)
        assert out[backend].success, (backend, out[backend].message)
    return out["python"], out["symbolic"]


def _force(res):
    return np.hypot(res.tip_force[:, 0], res.tip_force[:, 1])


@pytest.mark.parametrize("number, soil, end_time, peak_tol, q_tol", [
    # sand, the whole dig (penetration and curl, 11 s)
    (1, "sand", 0.0, 2e-5, 2e-6),
    # clay to the end of the penetration (3.5 s of 10 s): the largest loads, plastic all along
    (3, "clay", 3.5, 1e-4, 3e-5),
])
def test_symbolic_contact_equals_python_contact(shared_cache, number, soil, end_time, peak_tol,
                                                q_tol):
    ref, fast = _pair(number, soil, end_time)   # python (default), symbolic
    assert len(ref.t) == len(fast.t)
    f_ref, f_fast = _force(ref), _force(fast)
    assert f_ref.max() > 100.0            # the soil was really engaged
    assert abs(f_fast.max() - f_ref.max()) <= peak_tol * f_ref.max()
    assert np.abs(fast.q - ref.q).max() <= q_tol
    # the soil's own deflection agrees too (sign and size of the modal response)
    u_ref = ref.extra["soil_displacement_y"]
    u_fast = fast.extra["soil_displacement_y"]
    assert np.abs(u_ref).max() > 1e-6
    assert np.abs(u_fast - u_ref).max() <= 3e-3 * np.abs(u_ref).max()


def test_unknown_contact_backend_is_rejected(shared_cache):
    cfg = RunConfig(mesh_overrides=COARSE_MESH, contact_backend="fortran")
    with pytest.raises(ValueError, match="contact_backend"):
        run_scenario(paper_scenario(1), cfg)


def test_edge_resistance_equals_checked_functions():
    # The coupling's per-step FEE and bearing (cutting.EdgeResistance, arguments checked once)
    # against cutting_force_vector and edge_bearing_pressure, for random travel directions,
    # blade directions and depths in sand and clay: the same compiled model behind both, so
    # 1e-12 of the force scale; bad input still fails at construction, naming the field.
    from fem_soil import cutting
    from models.parameters import soil as soil_by_name
    rng = np.random.default_rng(17)
    for name in ("sand", "clay"):
        material = soil_by_name(name)
        fast = cutting.EdgeResistance(material, 0.35)
        for _ in range(300):
            u, b = rng.normal(size=2), rng.normal(size=2)
            u, b = u / np.linalg.norm(u), b / np.linalg.norm(b)
            depth = rng.uniform(-0.05, 0.5)
            want = cutting.cutting_force_vector(u, b, depth, 0.35, material)
            got = fast.cutting_force(u[0], u[1], b[0], b[1], depth)
            assert np.abs(np.asarray(got) - want).max() <= 1e-12 * max(1.0, np.abs(want).max())
            assert fast.bearing_pressure(depth, 0.05) == pytest.approx(
                cutting.edge_bearing_pressure(depth, material, 0.05), rel=1e-12, abs=1e-9)
    with pytest.raises(ValueError, match="width"):
        cutting.EdgeResistance(soil_by_name("sand"), 0.0)


def test_compiled_accept_equals_plain_rule():
    # kernels.accept_points against the acceptance rule written plainly (fem_soil.coupling's
    # docstring): unloaded points keep no deformation, slipping ones -C F and a cut along their
    # path (CutSurface.cut on a copy, itself checked against exact areas in test_cutting),
    # sticking ones delta_n + (r - r_n).  Random states with all three cases; the same
    # arithmetic: 1e-15 m, and the surfaces equal to 1e-15 m.
    from fem_soil.surface import CutSurface
    rng = np.random.default_rng(23)
    cases = set()
    for _ in range(200):
        surface = CutSurface(x_min=0.0, x_max=2.0, dx=0.01, ground_y=0.0, width=0.35)
        surface.cut((0.3, -0.05), (1.7, -0.1))
        plain = surface.copy()
        f_max = rng.choice([0.0, 1e3, 5e3], size=3)
        forces = rng.normal(size=(3, 2)) * 2e3 * (rng.random((3, 1)) > 0.2)
        slipping = (rng.random(3) > 0.5).astype(float)
        r_n = np.c_[rng.uniform(0.2, 1.8, 3), rng.uniform(-0.3, 0.0, 3)]
        r = r_n + rng.normal(size=(3, 2)) * 0.01
        deltas_n = rng.normal(size=(3, 2)) * 1e-3
        C = np.array([A @ A.T for A in rng.normal(size=(3, 2, 2)) * 1e-4])
        areas, deltas = np.empty(3), np.empty((3, 2))
        kernels.accept_points(f_max, forces, slipping, r, r_n, deltas_n, C, surface.x,
                              surface.h, surface.dx, areas, deltas)
        for k in range(3):
            if f_max[k] <= 0.0 or not np.any(forces[k]):
                want, volume, case = np.zeros(2), 0.0, "unloaded"
            elif slipping[k]:
                want, volume, case = -(C[k] @ forces[k]), plain.cut(r_n[k], r[k]), "slip"
            else:
                want, volume, case = deltas_n[k] + r[k] - r_n[k], 0.0, "stick"
            cases.add(case)
            assert np.abs(deltas[k] - want).max() <= 1e-15
            assert surface.width * areas[k] == pytest.approx(volume, rel=1e-12, abs=1e-15)
        assert np.abs(surface.h - plain.h).max() <= 1e-15
    assert cases == {"unloaded", "slip", "stick"}


@pytest.mark.parametrize("number, soil_model", [(1, "combined"), (3, "combined"),
                                                (5, "combined"), (3, "fee"), (1, "elastic")])
def test_compiled_soil_step_equals_reference_step(shared_cache, monkeypatch, number,
                                                  soil_model):
    # The soil's whole per-step update as one compiled call (kernels.soil_step: acceptance,
    # freeze, FEE held over its interval, bearing, filtered direction, bookkeeping) against the
    # same update with the resistances and bookkeeping in plain Python
    # (SoilCoupling._resist_reference, _accepted_reference), over whole digs at the default
    # step: sand, clay, the rock scenario (supervised, re-planned), the rigid-plastic model and
    # the elastic one (whose bucket cannot cut: both runs end at the same joint-limit failure).
    # The same arithmetic in the same order, compiled once inside one kernel and once as
    # separate calls: the runs differ by round-off carried along the dig.  Measured on this
    # mesh: joints 1.4e-12 rad, forces 9.4e-11 and the extra series 3.3e-10 of their scale
    # (default mesh, whole runs: 1.6e-11 rad, 6.8e-9, 6.5e-9).  1e-8 of each series' scale;
    # a wrong hold, branch, resistance or sum is O(1).
    import studies.run as run_module
    build = run_module.build_soil
    paths = {}

    def build_with(compiled):
        def build_soil(*args, **kwargs):
            soil = build(*args, **kwargs)
            if soil is not None:
                soil.compiled_step = compiled
                paths[compiled] = soil
            return soil
        return build_soil

    results = {}
    for compiled in (True, False):
        monkeypatch.setattr(run_module, "build_soil", build_with(compiled))
        cfg = RunConfig(mesh_overrides=COARSE_MESH, soil_model=soil_model,
                        solver=SolverSettings(end_time=8.0))
        results[compiled] = run_scenario(paper_scenario(number), cfg)
    fast, ref = results[True], results[False]
    assert fast.success == (soil_model != "elastic") and ref.success == fast.success
    assert fast.message == ref.message and len(fast.t) == len(ref.t)
    for name in ("t", "q", "dq", "torque", "tip_force"):
        a, b = getattr(fast, name), getattr(ref, name)
        assert np.abs(a - b).max() <= 1e-8 * max(1.0, np.abs(b).max()), name
    for name, b in ref.extra.items():
        a = fast.extra[name]
        assert np.abs(a - b).max() <= 1e-8 * max(1e-9, np.abs(b).max()), name
    if soil_model != "elastic":
        assert ref.extra["cutting_resistance"].max() > 0.0      # the FEE was in the runs
        assert ref.extra["collected_volume"][-1] > 0.0
    for key in ("collected_volume_m3", "removed_volume_m3"):
        assert fast.summary[key] == pytest.approx(ref.summary[key], rel=1e-8, abs=1e-15)
    assert np.abs(paths[True].surface.h - paths[False].surface.h).max() <= 1e-10    # m
