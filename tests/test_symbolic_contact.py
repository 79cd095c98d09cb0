"""The optimised contact path (Exudyn symbolic user functions, C++) against the straightforward
one (Python force and analytic-Jacobian user functions), issue 7.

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

from models.scenario import paper_scenario
from models.simulation import SolverSettings
from studies.run import RunConfig, run_scenario

COARSE_MESH = (("h_fine", 0.1), ("h_coarse", 0.3))


def _pair(number, soil, end_time):
    out = {}
    for backend in ("python", "symbolic"):
        cfg = RunConfig(mesh_overrides=COARSE_MESH, contact_backend=backend,
                        solver=SolverSettings(end_time=end_time))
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
