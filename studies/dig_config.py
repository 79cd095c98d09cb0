"""``vexcavator dig CONFIG.toml``: a user's own dig, validated field by field.

Format (SI units; points in the paper's Table 4 frame)::

    strategy = "penetration-curl"          # or "penetration-drag-curl", or "auto" (Step 3:
                                           # chosen from the force early in penetration)

    [path]
    start = [1.618, -0.613]                # A, m; the ground is at A's height
    lowest = [1.481, -0.910]               # H, m
    end = [1.021, -0.478]                  # B, m
    attack_angle = 1.76                    # alpha at A, rad

    [soil]
    type = "sand"                          # or "clay"
    # optional overrides: E, nu, rho, cohesion, friction_angle, soil_tool_friction_angle,
    # adhesion (SI)

    [obstacle]                             # optional buried rock
    center = [1.45, -0.85]                 # m
    radius = 0.08                          # m

    [controller]                           # optional
    name = "asmpidf"                       # asmpidf | pid | computed-torque
    # optional gain overrides by dotted name, e.g. "boom.kp0" = 4000.0

    [solver]                               # optional: step_size, end_time, settle_time (s),
    #                                        controller_hold ("auto", "implicit", "zoh")

    [durations]                            # optional segment durations, s
    penetration = 5.0
    curl = 5.0

Every unknown key, wrong type, NaN/inf or out-of-range value is a one-line error that names the
field; unreachable or limit-violating paths are rejected before any simulation starts.
"""
from __future__ import annotations

import difflib
import math
import tomllib
from pathlib import Path
from typing import Any

from models.parameters import ParameterError, soil as soil_by_name, with_overrides
from models.scenario import STRATEGIES, Rock, Scenario
from models.simulation import SolverSettings
from studies.errors import UserError

TOP_KEYS = ("strategy", "path", "soil", "obstacle", "controller", "solver", "durations",
            "soil_model", "n_modes", "imported_soil")
PATH_KEYS = ("start", "lowest", "end", "attack_angle")
CONTROLLERS = ("asmpidf", "pid", "computed-torque")
SOIL_MODELS = ("combined", "fee", "elastic", "none")
DURATION_KEYS = ("hold", "penetration", "drag", "curl")


def _unknown(keys, allowed, where: str):
    for key in keys:
        if key not in allowed:
            hint = difflib.get_close_matches(key, allowed, 1)
            extra = f"did you mean '{hint[0]}'?" if hint else f"allowed: {', '.join(allowed)}"
            raise UserError(f"{where}{key}: unknown field ({extra})")


def _number(value: Any, field: str, low: float | None = None, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise UserError(f"{field}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise UserError(f"{field} = {value!r}: must be finite")
    if positive and v <= 0:
        raise UserError(f"{field} = {v:g}: must be > 0")
    if low is not None and v < low:
        raise UserError(f"{field} = {v:g}: must be >= {low:g}")
    return v


def _point(value: Any, field: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise UserError(f"{field}: expected [x, y] in m, got {value!r}")
    return (_number(value[0], f"{field}[0]"), _number(value[1], f"{field}[1]"))


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise UserError(f"{key}: expected a table [{key}], got {value!r}")
    return value


def load(path) -> tuple[Scenario, dict]:
    """Parse and validate a dig config; returns (Scenario, run options dict)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"config: file not found: {path}") from None
    except tomllib.TOMLDecodeError as err:
        raise UserError(f"config: {path.name} is not valid TOML ({err})") from None
    return parse(data, name=path.stem)


def parse(data: dict, name: str = "dig") -> tuple[Scenario, dict]:
    _unknown(data, TOP_KEYS, "")
    strategy = data.get("strategy", "penetration-curl")
    if strategy not in (*STRATEGIES, "auto"):
        raise UserError(f"strategy: {strategy!r} unknown (allowed: {', '.join(STRATEGIES)}, "
                        f"auto)")
    path = _table(data, "path")
    _unknown(path, PATH_KEYS, "path.")
    for key in PATH_KEYS:
        if key not in path:
            raise UserError(f"path.{key}: missing (the [path] table needs "
                            f"{', '.join(PATH_KEYS)})")
    A, H, B = (_point(path[k], f"path.{k}") for k in ("start", "lowest", "end"))
    alpha = _number(path["attack_angle"], "path.attack_angle")
    if not H[1] < A[1]:
        raise UserError(f"path.lowest = {list(H)}: must lie below the ground at the start "
                        f"(y < {A[1]:g} m)")
    soil_table = dict(_table(data, "soil"))
    soil_type = soil_table.pop("type", "sand")
    try:
        with_overrides(soil_by_name(soil_type), soil_table, where="soil.")
    except ParameterError as err:
        raise UserError(str(err)) from None
    rock = None
    if "obstacle" in data:
        ob = _table(data, "obstacle")
        _unknown(ob, ("center", "radius"), "obstacle.")
        if "center" not in ob or "radius" not in ob:
            raise UserError("obstacle: needs center = [x, y] (m) and radius (m)")
        center = _point(ob["center"], "obstacle.center")
        radius = _number(ob["radius"], "obstacle.radius", positive=True)
        if center[1] + radius >= A[1]:
            raise UserError(f"obstacle.center = {list(center)}: the rock (radius {radius:g} m) "
                            f"must lie fully below the ground y = {A[1]:g} m")
        from fem_soil.mesh import SoilBlockSpec
        block = SoilBlockSpec()
        bottom = A[1] - block.depth
        if not (block.x_min < center[0] - radius and center[0] + radius < block.x_max
                and center[1] - radius > bottom):
            raise UserError(f"obstacle.center = {list(center)}: the rock (radius {radius:g} m) "
                            f"must lie inside the soil block x in ({block.x_min:g}, "
                            f"{block.x_max:g}) m, y > {bottom:g} m")
        rock = Rock(center=center, radius=radius)
    ctl = dict(_table(data, "controller"))
    controller = ctl.pop("name", "asmpidf")
    if controller not in CONTROLLERS:
        raise UserError(f"controller.name: {controller!r} unknown (allowed: "
                        f"{', '.join(CONTROLLERS)})")
    if ctl:
        from controller.asmpidf import tuned_gains
        try:
            with_overrides(tuned_gains(), ctl, where="controller.")
        except ParameterError as err:
            raise UserError(str(err)) from None
    solver_table = _table(data, "solver")
    try:
        solver = with_overrides(SolverSettings(), solver_table, where="solver.")
    except ParameterError as err:
        raise UserError(str(err)) from None
    durations = _table(data, "durations")
    _unknown(durations, DURATION_KEYS, "durations.")
    dur = tuple((k, _number(v, f"durations.{k}", positive=(k != "hold"), low=0.0))
                for k, v in durations.items())
    soil_model = data.get("soil_model", "combined")
    if soil_model not in SOIL_MODELS:
        raise UserError(f"soil_model: {soil_model!r} unknown (allowed: {', '.join(SOIL_MODELS)})")
    n_modes = data.get("n_modes", 10)
    if isinstance(n_modes, bool) or not isinstance(n_modes, int) or n_modes < 1:
        raise UserError(f"n_modes = {n_modes!r}: must be an integer >= 1")
    imported = ()
    if "imported_soil" in data:
        imp = _table(data, "imported_soil")
        _unknown(imp, ("kind", "files", "units", "rho"), "imported_soil.")
        kind = imp.get("kind")
        if kind not in ("ansys", "abaqus"):
            raise UserError(f"imported_soil.kind: {kind!r} unknown (allowed: ansys, abaqus)")
        files = imp.get("files")
        if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
            raise UserError("imported_soil.files: expected a list of file or folder paths")
        rho = _number(imp.get("rho"), "imported_soil.rho", positive=True)
        imported = (kind, tuple(files), str(imp.get("units", "m-kg-N")), rho)
    scenario = Scenario(name=name, A=A, H=H, B=B, alpha=alpha, strategy=strategy,
                        soil=soil_type, rock=rock, durations=dur)
    options = dict(controller=controller, soil_model=soil_model, n_modes=n_modes,
                   imported_soil=imported,
                   solver=solver, soil_overrides=tuple(soil_table.items()),
                   controller_overrides=tuple(ctl.items()))
    return scenario, options


def validate_path(scenario: Scenario) -> None:
    """Raise (KinematicsError) before any simulation if the path is unreachable or leaves the
    joint limits."""
    from models.parameters import ExcavatorParameters
    from studies.run import build_trajectory
    build_trajectory(scenario, ExcavatorParameters())
    if scenario.strategy == "auto":        # both possible paths must be valid
        build_trajectory(scenario, ExcavatorParameters(), "penetration-drag-curl")
