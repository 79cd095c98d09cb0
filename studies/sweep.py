"""Parameter sweeps: a base dig x parameter axes, run in parallel, resumable, one tidy table.

What a study is
---------------
A study is a *base* dig and a grid of parameter *axes* over it.

* **strategy** (axis, default ``penetration-curl``) chooses the base: ``penetration-curl`` is
  Table 4 scenario 1, ``penetration-drag-curl`` is Table 4 scenario 3.  A, B and alpha are the
  scenario's Table 4 values; the ground is at A's height (as in :mod:`models.scenario`).
* **depth** (axis, m, default: the base's own Table 4 depth) is the depth of the lowest point H
  below the ground.  The path is built from it: H keeps its Table 4 x and moves to
  ``y = ground - depth``; A, B and alpha stay.  A depth the arm cannot reach, or that puts a
  joint outside its Eq. 7 limits anywhere on the path, is *not* an error of the study: that
  point becomes a failed row whose message is the KinematicsError's (the sweep goes on).
* **soil** (axis, ``sand`` | ``clay``; default both), **controller** (``asmpidf`` | ``pid`` |
  ``computed-torque``; default ``asmpidf``) and **soil_model** (``combined`` | ``fee`` |
  ``elastic`` | ``none``; default ``combined``).
* **param**: any numeric parameter by its dotted name, one value (fixed) or several (an axis):

  ============================ ==============================================================
  ``soil.<field>``             :class:`models.parameters.SoilMaterial` (E, nu, rho, cohesion,
                               friction_angle, ...), on the row's soil -> RunConfig.soil_overrides
  ``mesh.<field>``             :class:`fem_soil.mesh.SoilBlockSpec` (h_fine, h_coarse, depth,
                               ...; not ground_y / bucket_width, which follow the scenario)
                               -> RunConfig.mesh_overrides
  ``controller.<joint>.<f>``   ASMPIDF gains (:class:`models.parameters.JointControlGains`) on
                               :func:`controller.asmpidf.tuned_gains` -> controller_overrides
                               (the ``pid`` controller uses their kp0, ki0, kd0)
  ``solver.<field>``           :class:`models.simulation.SolverSettings` (step_size, settle_time,
                               end_time, ...) -> RunConfig.solver
  ``excavator.<field>``        :class:`models.parameters.ExcavatorParameters` scalars, links
                               as ``excavator.boom.mass`` -> run_scenario(params=...)
  ``rock.x``, ``rock.y``,      a buried rock (cylinder across the trench): centre (m, Table 4
  ``rock.radius``,             frame, absolute), radius (m, default 0.10; 0 = no rock),
  ``rock.youngs_modulus``      modulus (Pa); x and y are both needed once any rock.* is given
  ``duration.<segment>``       segment duration in s: hold, penetration, drag, curl (a segment
                               the row's strategy does not have is ignored)
  ``n_modes``                  number of FE soil modes (integer) -> RunConfig.n_modes
  ============================ ==============================================================

Values are written ``a,b,c`` or ``start:stop:count`` (inclusive linspace, rounded to 12
significant digits so ``0.15:0.35:5`` hashes like the typed list ``0.15,0.2,0.25,0.3,0.35``).

Grid order (the order of the rows of results.csv): strategy, controller, soil_model, soil, the
params in the order given, depth last (varies fastest).

Study file (TOML, read with tomllib) -- the same keys as the flags::

    name = "soil-depth"                      # optional label
    strategy = "penetration-curl"            # string or list
    soil = ["sand", "clay"]
    depth = "0.15:0.50:8"                    # list, number, "start:stop:count" or
                                             # {start = 0.15, stop = 0.5, count = 8}
    controller = "asmpidf"
    soil_model = "combined"
    timeseries_dt = 0.005                    # s between stored time-series samples (0: all)
    [param]
    "soil.E" = [8e6, 10e6]                   # quoted dotted keys, or nested tables:
    mesh.h_fine = 0.05                       # (TOML dotted keys) -> "mesh.h_fine"
    duration.penetration = 5.0

Flags given on the command line replace the file's value of the same key (``--param NAME=...``
replaces that one parameter).  Every key and value is checked; a bad one is a one-line
:class:`studies.errors.UserError` naming the key and what is allowed (unknown names get a
did-you-mean).

Run identity and storage
------------------------
Each grid point is keyed by ``sha256`` of the canonical JSON (sorted keys, floats by repr, no
NaN) of ``{"spec": spec, "code_version": code_version()}``, where ``spec`` is the full resolved
input: the Scenario (A, H, B, alpha, strategy, soil, rock, durations, name), the RunConfig
(controller, soil_model, n_modes, every SolverSettings field, and the soil/mesh/controller
override pairs sorted by name), and the excavator override pairs.  Defaults that live in code
are covered by :func:`code_version`: a sha256 over the source of ``models/``, ``fem_soil/``,
``controller/`` and ``studies/run.py`` plus the Exudyn version, so any change there starts
fresh runs (old ones stay on disk, unused); ``$VEXCAVATOR_CODE_VERSION`` pins it instead.
Computed once per process: a worker whose code differs from the driver's refuses the run
(a transient failure, retried by the next sweep).

OUT/runs/<hash>/ holds ``timeseries.npz`` (written first) and ``summary.json`` (written last:
its presence with the matching hash marks the run finished).  Both are written atomically (temp
file + rename, :mod:`models.io`) by the driver the moment the result arrives.  summary.json is
run_scenario's summary plus a ``sweep`` block (hash, status, error type, message, inputs, spec,
code version, wall and CPU time, worker).  The time series is an ``.npz`` of float32 arrays sampled
every ``timeseries_dt`` s (default 5 ms; last sample kept), the segment labels as uint16
codes + a label array (~170 kB for an 11 s run, 30 columns).  Why npz, not CSV.gz: the
numbers come back bit-exact and typed, with one ``np.load`` (~4 ms a run) and no parsing or type
guessing, no pickle is needed (``allow_pickle=False``), and it is still ~1.3x smaller than a
CSV.gz of the same float32 values.  :func:`read_timeseries` reads it back.

Re-running a sweep skips finished runs (``force`` recomputes all, ``retry_failed`` recomputes
failed ones).  A failed run (the solver diverged, a joint left its limits, the path is
unreachable, any exception) is stored with status ``failed`` and its message, and counts as
finished (it is deterministic).  A failure of the machinery (a worker process died, a worker
runs other code) is stored as ``transient`` and is retried by the next sweep.  OUT/results.csv
is rebuilt from the per-run files (so SIGKILL and restart lose no finished run), rewritten
atomically every few seconds during a sweep (unfinished points with status ``pending``) and
at the end; OUT/results.parquet too if pyarrow is importable; OUT/study.json describes the
grid (for :func:`report_from_dir`).

Execution
---------
One function, :func:`run_point` (point dict -> record dict), is submitted either to a local
process pool (default, all cores, ``workers``) or to a Dask distributed scheduler
(``scheduler`` = address or Client).  Workers build their own Exudyn systems; the driver
builds every distinct FE soil reduction into the cache first (:mod:`fem_soil.cache`), so
workers only read it (a worker on another machine without the shared cache rebuilds it).
Results travel back to the driver, which alone writes files: where a run ran cannot change
what is stored.  Local workers are started by ``forkserver`` (``spawn`` where unavailable),
never by fork from a process with threads; a script that calls :func:`run_sweep` must
therefore guard its top level with ``if __name__ == "__main__":``.  Local workers exit when
the driver dies.
"""
from __future__ import annotations

import argparse
import dataclasses
import difflib
import functools
import hashlib
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from models import io
from studies.errors import UserError

# --------------------------------------------------------------------------------------------
# constants

STRATEGIES = ("penetration-curl", "penetration-drag-curl")
BASE_SCENARIO = {"penetration-curl": 1, "penetration-drag-curl": 3}
SOILS = ("sand", "clay")
CONTROLLERS = ("asmpidf", "pid", "computed-torque")
SOIL_MODELS = ("combined", "fee", "elastic", "none")
DEPTH_LIMITS = (0.0, 3.0)          # m, open below, closed above
DURATION_SEGMENTS = ("hold", "penetration", "drag", "curl")
SEGMENTS_OF = {"penetration-curl": ("hold", "penetration", "curl"),
               "penetration-drag-curl": ("hold", "penetration", "drag", "curl")}
DEFAULT_ROCK_RADIUS = 0.10         # m, as the paper scenarios 5 and 6 (models.scenario)
DEFAULT_TIMESERIES_DT = 0.005      # s
SWEEP_FORMAT = 1                   # layout of OUT/runs/<hash>/; bump when it changes
TABLE_WRITE_INTERVAL = 5.0         # s between interim rewrites of results.csv
STUDY_KEYS = ("name", "strategy", "soil", "depth", "controller", "soil_model", "param",
              "timeseries_dt")

#: Columns of results.csv besides the inputs and metrics, in this order.
STATUS_COLUMNS = ("status", "error_type", "message", "run_hash")
#: Columns that depend on where and when a run ran, not on its input (always last).
VOLATILE_COLUMNS = ("wall_time_s", "cpu_time_s", "sim_wall_time_s", "real_time_factor",
                    "worker")
JOINTS = ("boom", "arm", "bucket")
JOINT_METRICS = ("travel_rad", "t_ref_final_s", "overshoot_rad", "overshoot_pct",
                 "settling_band_rad", "settling_time_abs_s", "settling_time_s",
                 "steady_state_error_rad", "steady_state_error_pct", "rms_error_rad",
                 "peak_torque_Nm", "energy_J")
#: Metric columns always present (empty when a run has none), in this order; further summary
#: entries follow in first-seen order.  total_energy_J is derived: the sum of the joints'.
METRIC_COLUMNS = (tuple(f"{j}_{m}" for j in JOINTS for m in JOINT_METRICS)
                  + ("total_energy_J", "tip_force_peak_N", "penetration_depth_m",
                     "collected_volume_m3", "removed_volume_m3", "sim_time_s",
                     "tip_final_x_m", "tip_final_y_m"))
# summary.json entries that are inputs (already columns), timing, or per-run metadata
_NOT_METRICS = {"scenario", "soil", "strategy", "controller", "success", "message", "sweep",
                "wall_time_s", "real_time_factor", "input_hash", "versions"}


# --------------------------------------------------------------------------------------------
# the parameter catalogue


@dataclass(frozen=True)
class ParamInfo:
    """One sweepable numeric parameter: its group, its name inside the group, unit, range."""
    name: str
    group: str   # soil | mesh | controller | solver | excavator | rock | duration | n_modes
    key: str              # name inside the group (e.g. 'h_fine', 'boom.k1', 'x')
    unit: str
    integer: bool = False
    low: float | None = None     # only for groups without their own ParameterSet checks
    high: float | None = None    # (closed above)
    low_open: bool = False


def _numeric_fields(obj, prefix: str) -> dict[str, str]:
    """{dotted field name: unit} of the scalar numeric fields of a ParameterSet, recursively."""
    from models.parameters import ParameterSet
    out = {}
    for f in dataclasses.fields(obj):
        if f.name.startswith("_"):
            continue
        value = getattr(obj, f.name)
        if isinstance(value, ParameterSet):
            out.update(_numeric_fields(value, f"{prefix}{f.name}."))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            out[prefix + f.name] = f.metadata.get("unit", "")
    return out


@functools.lru_cache(maxsize=1)
def parameter_catalogue() -> dict[str, ParamInfo]:
    """Every parameter name accepted by ``param`` (see the module docstring), in a fixed order."""
    from controller.asmpidf import tuned_gains
    from fem_soil.mesh import SoilBlockSpec
    from models.parameters import ExcavatorParameters, soil
    from models.simulation import SolverSettings

    cat: dict[str, ParamInfo] = {}

    def add(group, fields, skip=()):
        for key, unit in fields.items():
            if key not in skip:
                cat[f"{group}.{key}"] = ParamInfo(f"{group}.{key}", group, key, unit)

    add("soil", _numeric_fields(soil("sand"), ""))
    add("mesh", _numeric_fields(SoilBlockSpec(), ""), skip=("ground_y", "bucket_width"))
    add("controller", _numeric_fields(tuned_gains(), ""))
    add("solver", _numeric_fields(SolverSettings(), ""))
    add("excavator", _numeric_fields(ExcavatorParameters(), ""))
    for key, unit, low, high, low_open in (("x", "m", -10.0, 10.0, False),
                                           ("y", "m", -10.0, 10.0, False),
                                           ("radius", "m", 0.0, 5.0, False),
                                           ("youngs_modulus", "Pa", 0.0, 1e13, True)):
        cat[f"rock.{key}"] = ParamInfo(f"rock.{key}", "rock", key, unit, low=low, high=high,
                                       low_open=low_open)
    for seg in DURATION_SEGMENTS:
        cat[f"duration.{seg}"] = ParamInfo(f"duration.{seg}", "duration", seg, "s",
                                           low=0.0, high=1e4, low_open=seg != "hold")
    cat["n_modes"] = ParamInfo("n_modes", "n_modes", "n_modes", "-", integer=True, low=1,
                               high=500)
    return cat


def parameter_unit(name: str) -> str:
    """Unit of an input column ('depth' -> 'm', 'soil.E' -> 'Pa'); '' if unknown."""
    if name == "depth":
        return "m"
    info = parameter_catalogue().get(name)
    return info.unit if info is not None else ""


def _did_you_mean(name: str, allowed: Iterable[str]) -> str:
    allowed = list(allowed)
    hint = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
    if hint:
        return f"did you mean '{hint[0]}'?"
    if len(allowed) <= 12:
        return "allowed: " + ", ".join(allowed)
    groups = sorted({a.split(".")[0] + (".*" if "." in a else "") for a in allowed})
    return "allowed: " + ", ".join(groups) + " (see studies/sweep.py)"


# --------------------------------------------------------------------------------------------
# value parsing


def _round(v: float) -> float:
    """Round to 12 significant digits (linspace noise must not change a run's hash)."""
    return float(f"{v:.12g}")


def _number(where: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise UserError(f"{where}: expected a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise UserError(f"{where}: must be finite, got {v!r}")
    return v


def _parse_number_text(where: str, text: str) -> float:
    try:
        return _number(where, float(text))
    except ValueError:
        raise UserError(f"{where}: expected a number, got {text.strip()!r}") from None


def parse_values(where: str, spec: Any) -> tuple[float, ...]:
    """Numbers from ``a,b,c``, ``start:stop:count`` (inclusive linspace), a number, a list of
    numbers or a {start, stop, count} table; raises UserError naming ``where``."""
    if isinstance(spec, Mapping):
        unknown = set(spec) - {"start", "stop", "count"}
        if unknown or len(spec) != 3:
            raise UserError(f"{where}: a range table needs exactly start, stop, count "
                            f"(got {', '.join(sorted(map(str, spec))) or 'nothing'})")
        return _linspace(where, spec["start"], spec["stop"], spec["count"])
    if isinstance(spec, str):
        text = spec.strip()
        if not text:
            raise UserError(f"{where}: no value given")
        if ":" in text:
            parts = text.split(":")
            if len(parts) != 3:
                raise UserError(f"{where}: a range is start:stop:count, got {text!r}")
            start, stop = (_parse_number_text(where, p) for p in parts[:2])
            try:
                count = int(parts[2])
            except ValueError:
                raise UserError(f"{where}: range count must be an integer >= 1, got "
                                f"{parts[2].strip()!r}") from None
            return _linspace(where, start, stop, count)
        return tuple(_round(_parse_number_text(where, p)) for p in text.split(","))
    if isinstance(spec, (list, tuple)):
        if not spec:
            raise UserError(f"{where}: empty list")
        return tuple(_round(_number(where, v)) for v in spec)
    return (_round(_number(where, spec)),)


def _linspace(where, start, stop, count) -> tuple[float, ...]:
    start, stop = _number(where, start), _number(where, stop)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise UserError(f"{where}: range count must be an integer >= 1, got {count!r}")
    return tuple(_round(v) for v in np.linspace(start, stop, int(count)))


def parse_choices(where: str, spec: Any, allowed: Sequence[str]) -> tuple[str, ...]:
    """Names from ``a,b`` or a string or list of strings, each one of ``allowed``."""
    if isinstance(spec, str):
        items = [s.strip() for s in spec.split(",")]
    elif isinstance(spec, (list, tuple)):
        items = list(spec)
    else:
        raise UserError(f"{where}: expected a name or a list of names "
                        f"({', '.join(allowed)}), got {spec!r}")
    if not items:
        raise UserError(f"{where}: empty list (allowed: {', '.join(allowed)})")
    for item in items:
        if not isinstance(item, str) or item not in allowed:
            hint = difflib.get_close_matches(str(item), allowed, n=1)
            extra = f"did you mean '{hint[0]}'? " if hint else ""
            raise UserError(f"{where}: {item!r} unknown ({extra}allowed: {', '.join(allowed)})")
    _no_duplicates(where, items)
    return tuple(items)


def _no_duplicates(where, values):
    seen = set()
    for v in values:
        if v in seen:
            raise UserError(f"{where}: value {v!r} given twice")
        seen.add(v)


# --------------------------------------------------------------------------------------------
# the study


@dataclass(frozen=True)
class Study:
    """A sweep definition: the axes of the grid (see the module docstring).

    Attributes (each a tuple of values; one value = fixed): strategy, soil, controller,
    soil_model (names); depth (m; None = each base scenario's Table 4 depth); param:
    ((dotted name, (values...)), ...) in the order given; timeseries_dt: s between stored
    time-series samples (0 = every step).  Validated on construction (UserError).
    """
    name: str = "sweep"
    strategy: tuple = ("penetration-curl",)
    soil: tuple = SOILS
    depth: tuple | None = None
    controller: tuple = ("asmpidf",)
    soil_model: tuple = ("combined",)
    param: tuple = ()
    timeseries_dt: float = DEFAULT_TIMESERIES_DT

    def __post_init__(self):
        put = functools.partial(object.__setattr__, self)
        if not isinstance(self.name, str) or not self.name.strip():
            raise UserError(f"name: expected a non-empty string, got {self.name!r}")
        put("strategy", parse_choices("strategy", self.strategy, STRATEGIES))
        put("soil", parse_choices("soil", self.soil, SOILS))
        put("controller", parse_choices("controller", self.controller, CONTROLLERS))
        put("soil_model", parse_choices("soil_model", self.soil_model, SOIL_MODELS))
        if self.depth is not None:
            depths = parse_values("depth", self.depth)
            lo, hi = DEPTH_LIMITS
            for d in depths:
                if not lo < d <= hi:
                    raise UserError(f"depth = {d:g} m: allowed in ({lo:g}, {hi:g}] m (depth "
                                    f"of H below the ground)")
            _no_duplicates("depth", depths)
            put("depth", depths)
        dt = _number("timeseries_dt", self.timeseries_dt)
        if not 0.0 <= dt <= 10.0:
            raise UserError(f"timeseries_dt = {dt:g} s: allowed in [0, 10] s (0 = every step)")
        put("timeseries_dt", dt)
        put("param", _check_params(self.param))

    # ---- construction -------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], where: str = "") -> "Study":
        """A study from a dict with the study-file keys (``where`` prefixes error messages)."""
        if not isinstance(data, Mapping):
            raise UserError(f"{where}expected a table of study keys")
        kw = {}
        for key, value in data.items():
            if key not in STUDY_KEYS:
                raise UserError(f"{where}{key}: unknown key ({_did_you_mean(key, STUDY_KEYS)})")
            kw[key] = value
        if "param" in kw:
            if not isinstance(kw["param"], Mapping):
                raise UserError(f"{where}param: expected a table of NAME = VALUES")
            kw["param"] = tuple(_flatten_param_table(kw["param"]).items())
        try:
            return cls(**kw)
        except UserError as err:
            raise UserError(f"{where}{err}") from None

    @classmethod
    def from_toml(cls, path) -> "Study":
        """Read a study file (TOML); errors name the file and the key."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise UserError(f"{path}: study file not found") from None
        except OSError as err:
            raise UserError(f"{path}: cannot read ({err.strerror})") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
            raise UserError(f"{path}: not valid TOML ({str(err).splitlines()[0]})") from None
        return cls.from_mapping(data, where=f"{path}: ")

    def replace(self, **changes) -> "Study":
        """A copy with some keys replaced (``param`` entries merged by name)."""
        if "param" in changes:
            merged = dict(self.param)
            merged.update(dict(changes["param"]))
            changes["param"] = tuple(merged.items())
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        """The study as plain data (the study-file keys)."""
        return dict(name=self.name, strategy=list(self.strategy), soil=list(self.soil),
                    depth=None if self.depth is None else list(self.depth),
                    controller=list(self.controller), soil_model=list(self.soil_model),
                    param={k: list(v) for k, v in self.param},
                    timeseries_dt=self.timeseries_dt)

    # ---- the grid -----------------------------------------------------------------------
    @property
    def input_columns(self) -> tuple[str, ...]:
        """Input columns of results.csv, in order."""
        return ("strategy", "controller", "soil_model", "soil",
                *(name for name, _ in self.param), "depth")

    def varying(self) -> tuple[str, ...]:
        """Input columns with more than one value."""
        out = [n for n in ("strategy", "controller", "soil_model", "soil")
               if len(getattr(self, n)) > 1]
        out += [name for name, values in self.param if len(values) > 1]
        if self.depth is not None and len(self.depth) > 1 or (
                self.depth is None and len(self.strategy) > 1):
            out.append("depth")
        return tuple(out)

    def points(self, code_version_text: str | None = None) -> list[dict]:
        """Every grid point in grid order: dicts with index, inputs, spec, hash, code_version,
        timeseries_dt (plain JSON data, picklable).  Raises UserError for a parameter value
        that is invalid at some point (the message names it)."""
        cv = code_version() if code_version_text is None else code_version_text
        names = [name for name, _ in self.param]
        out = []
        varying = self.varying()
        combos = itertools.product(self.strategy, self.controller, self.soil_model, self.soil,
                                   *(values for _, values in self.param))
        for strategy, controller, soil_model, soil_name, *values in combos:
            depths = self.depth if self.depth is not None else (base_depth(strategy),)
            for depth in depths:
                inputs = dict(strategy=strategy, controller=controller, soil_model=soil_model,
                              soil=soil_name)
                inputs.update(zip(names, values))
                inputs["depth"] = depth
                spec = point_spec(inputs)
                try:
                    inputs_from_spec(spec)          # validate every object once, here
                except UserError:
                    raise
                except ValueError as err:          # ParameterError and friends
                    where = ", ".join(f"{k}={_fmt(v)}" for k, v in inputs.items()
                                      if k in varying)
                    raise UserError(f"{_one_line(err)}" + (f" (at {where})" if where else "")) \
                        from None
                out.append(dict(index=len(out), inputs=inputs, spec=spec, code_version=cv,
                                hash=run_hash(spec, cv), timeseries_dt=self.timeseries_dt))
        return out


def _flatten_param_table(table: Mapping, prefix: str = "") -> dict:
    """TOML [param] with nested tables (dotted keys) -> {dotted name: value}; a table with
    exactly start/stop/count is a range value, not a nesting level."""
    out = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and not ({"start", "stop", "count"} >= set(value)
                                               and value):
            out.update(_flatten_param_table(value, prefix=name + "."))
        else:
            out[name] = value
    return out


def _check_params(param) -> tuple:
    """Validate ((name, values), ...): known names, numbers, ranges of the own-range groups."""
    if isinstance(param, Mapping):
        param = tuple(param.items())
    cat = parameter_catalogue()
    out, seen = [], set()
    for item in param:
        if not (isinstance(item, (list, tuple)) and len(item) == 2):
            raise UserError(f"param: expected (name, values) pairs, got {item!r}")
        name, values = item
        where = f"param {name}"
        if name in ("mesh.ground_y", "mesh.bucket_width"):
            raise UserError(f"{where}: not a parameter: it follows the scenario (the ground at "
                            f"A's height, excavator.bucket_width)")
        if name not in cat:
            raise UserError(f"{where}: unknown parameter ({_did_you_mean(str(name), cat)})")
        if name in seen:
            raise UserError(f"{where}: given twice")
        seen.add(name)
        info = cat[name]
        values = parse_values(where, values)
        _no_duplicates(where, values)
        for v in values:
            if info.integer and v != int(v):
                raise UserError(f"{name} = {v:g}: allowed an integer in [{info.low:g}, "
                                f"{info.high:g}]")
            if info.low is not None:
                low_ok = v > info.low if info.low_open else v >= info.low
                if not (low_ok and v <= info.high):
                    bracket = "(" if info.low_open else "["
                    unit = "" if info.unit == "-" else f" {info.unit}"
                    raise UserError(f"{name} = {v:g}{unit}: allowed in {bracket}{info.low:g}, "
                                    f"{info.high:g}]{unit}")
        out.append((name, tuple(int(v) if info.integer else v for v in values)))
    names = {n for n, _ in out}
    rock = {n for n in names if n.startswith("rock.")}
    if rock and not {"rock.x", "rock.y"} <= rock:
        raise UserError("param rock.x / rock.y: both are needed once a rock.* parameter is "
                        "given (rock centre in m, Table 4 frame)")
    return tuple(out)


# --------------------------------------------------------------------------------------------
# point -> run inputs (shared by the driver and the workers)


@functools.lru_cache(maxsize=4)
def _base_row(strategy: str) -> dict:
    from models.paper_data import TABLE4
    return TABLE4[BASE_SCENARIO[strategy]]


def base_depth(strategy: str) -> float:
    """The base scenario's Table 4 depth of H below the ground (A's height), m."""
    row = _base_row(strategy)
    return _round(row["A"][1] - row["H"][1])


def point_spec(inputs: Mapping[str, Any]) -> dict:
    """The full resolved input of a grid point as plain JSON data (what is hashed).

    inputs: strategy, controller, soil_model, soil, depth (m) and dotted parameter values.
    """
    from models.simulation import SolverSettings
    from models.scenario import Rock

    cat = parameter_catalogue()
    strategy = inputs["strategy"]
    row = _base_row(strategy)
    A, H, B = row["A"], row["H"], row["B"]
    ground = float(A[1])
    groups: dict[str, list] = {g: [] for g in ("soil", "mesh", "controller", "solver",
                                               "excavator", "rock", "duration")}
    n_modes = 10
    for name, value in inputs.items():
        info = cat.get(name)
        if info is None:
            continue
        if info.group == "n_modes":
            n_modes = int(value)
        else:
            groups[info.group].append((info.key, value))
    rock_values = dict(groups["rock"])
    rock = None
    if rock_values and rock_values.get("radius", DEFAULT_ROCK_RADIUS) > 0:
        rock = dict(center=[float(rock_values["x"]), float(rock_values["y"])],
                    radius=float(rock_values.get("radius", DEFAULT_ROCK_RADIUS)),
                    youngs_modulus=float(rock_values.get(
                        "youngs_modulus", Rock.__dataclass_fields__["youngs_modulus"].default)))
    durations = [[seg, float(v)] for seg, v in sorted(
        groups["duration"], key=lambda kv: DURATION_SEGMENTS.index(kv[0]))
        if seg in SEGMENTS_OF[strategy]]
    solver = dataclasses.asdict(SolverSettings())
    solver = {k: v for k, v in solver.items() if not k.startswith("_")}
    solver.update({k: float(v) for k, v in groups["solver"]})

    def pairs(group):
        return sorted([[k, float(v)] for k, v in groups[group]])

    scenario = dict(name=f"sweep-{strategy}", A=[float(A[0]), float(A[1])],
                    H=[float(H[0]), _round(ground - float(inputs["depth"]))],
                    B=[float(B[0]), float(B[1])], alpha=float(row["alpha"]),
                    strategy=strategy, soil=inputs["soil"], rock=rock, durations=durations)
    config = dict(controller=inputs["controller"], soil_model=inputs["soil_model"],
                  n_modes=n_modes, solver=solver, soil_overrides=pairs("soil"),
                  mesh_overrides=pairs("mesh"), controller_overrides=pairs("controller"))
    return dict(format=SWEEP_FORMAT, scenario=scenario, config=config,
                excavator_overrides=pairs("excavator"))


def inputs_from_spec(spec: Mapping[str, Any]):
    """(Scenario, RunConfig, ExcavatorParameters) of a point spec; ParameterError (a
    ValueError with a one-line message) for an invalid value."""
    from controller.asmpidf import tuned_gains
    from models.parameters import ExcavatorParameters, soil as soil_by_name, with_overrides
    from models.scenario import Rock, Scenario
    from models.simulation import SolverSettings
    from studies.run import RunConfig

    s, c = spec["scenario"], spec["config"]
    rock = None
    if s["rock"] is not None:
        rock = Rock(center=tuple(s["rock"]["center"]), radius=s["rock"]["radius"],
                    youngs_modulus=s["rock"]["youngs_modulus"])
    scenario = Scenario(name=s["name"], A=tuple(s["A"]), H=tuple(s["H"]), B=tuple(s["B"]),
                        alpha=s["alpha"], strategy=s["strategy"], soil=s["soil"], rock=rock,
                        durations=tuple((k, v) for k, v in s["durations"]), number=None)
    solver = SolverSettings(**c["solver"])
    config = RunConfig(controller=c["controller"], soil_model=c["soil_model"],
                       n_modes=int(c["n_modes"]), solver=solver,
                       soil_overrides=tuple((k, v) for k, v in c["soil_overrides"]),
                       mesh_overrides=tuple((k, v) for k, v in c["mesh_overrides"]),
                       controller_overrides=tuple((k, v) for k, v in c["controller_overrides"]))
    params = ExcavatorParameters()
    if spec["excavator_overrides"]:
        params = with_overrides(params, dict(spec["excavator_overrides"]), where="excavator.")
    # validate what run_scenario would only meet later (same calls as studies.run)
    if config.soil_overrides:
        with_overrides(soil_by_name(scenario.soil), dict(config.soil_overrides), where="soil.")
    if config.controller_overrides:
        with_overrides(tuned_gains(), dict(config.controller_overrides), where="controller.")
    soil_block_spec(scenario, config, params)
    return scenario, config, params


def soil_block_spec(scenario, config, params):
    """The FE soil block of a run: the one studies.run.build_soil uses (for cache warming)."""
    from studies.run import soil_block_spec as run_spec
    return run_spec(scenario, config, params)


# --------------------------------------------------------------------------------------------
# hashing


_CODE_DIRS = ("models", "fem_soil", "controller")
_CODE_FILES = ("studies/run.py",)


CODE_VERSION_ENV = "VEXCAVATOR_CODE_VERSION"


def code_version() -> str:
    """The code version that enters every run hash.

    ``$VEXCAVATOR_CODE_VERSION`` if set and non-empty (a pin: for tests, or for workers known
    to run the same code from differently laid-out files), else
    'vexcavator-src-<16 hex>+exudyn-<version>': sha256 over the relative paths and bytes of
    every .py file in models/, fem_soil/, controller/ and of studies/run.py (the code that
    decides a run's numbers), plus the Exudyn version (read without importing Exudyn)."""
    pinned = os.environ.get(CODE_VERSION_ENV, "").strip()
    return pinned if pinned else _source_version()


@functools.lru_cache(maxsize=1)
def _source_version() -> str:
    from importlib import metadata
    root = Path(__file__).resolve().parent.parent
    files = sorted(p for d in _CODE_DIRS for p in (root / d).glob("*.py"))
    files += [root / f for f in _CODE_FILES]
    h = hashlib.sha256()
    for p in files:
        h.update(p.relative_to(root).as_posix().encode() + b"\0")
        h.update(p.read_bytes() + b"\0")
    try:
        exudyn = metadata.version("exudyn")
    except metadata.PackageNotFoundError:
        exudyn = "unknown"
    return f"vexcavator-src-{h.hexdigest()[:16]}+exudyn-{exudyn}"


def canonical_json(data: Any) -> str:
    """Sorted-key, compact JSON (floats by repr); NaN/inf are refused."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_hash(spec: Mapping[str, Any], code_version_text: str) -> str:
    """sha256 hex of a point's full input and the code version (see the module docstring)."""
    return hashlib.sha256(canonical_json({"spec": spec, "code_version": code_version_text})
                          .encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# one run (executed in a worker)


def _one_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _sweep_block(point, status, error_type, message, transient, wall, worker,
                 cpu=None) -> dict:
    return dict(hash=point["hash"], status=status, error_type=error_type, message=message,
                transient=bool(transient), index=point["index"], inputs=point["inputs"],
                spec=point["spec"], code_version=point["code_version"], format=SWEEP_FORMAT,
                wall_time_s=wall, cpu_time_s=cpu, worker=worker)


def failure_record(point: Mapping, error_type: str, message: str, transient: bool = False,
                   wall_time_s: float = 0.0, worker: str | None = None) -> dict:
    """A record for a run that produced no simulation result."""
    summary = dict(success=False, message=message)
    summary["sweep"] = _sweep_block(point, "failed", error_type, message, transient,
                                    wall_time_s, worker or _worker_id())
    return dict(hash=point["hash"], summary=summary, series=None)


def run_point(point: Mapping[str, Any]) -> dict:
    """Run one grid point; never raises for a failing run.

    point: a dict from :meth:`Study.points`.  Returns {'hash', 'summary' (run_scenario's
    summary plus the 'sweep' block), 'series' (compact time series, dict of arrays, or None)}.
    This is the only function submitted to the process pool or to Dask.
    """
    t0, c0 = time.perf_counter(), time.process_time()
    worker = _worker_id()
    if point["code_version"] != code_version():
        return failure_record(point, "CodeVersionMismatch",
                              f"this worker runs {code_version()}, the driver "
                              f"{point['code_version']}", transient=True,
                              wall_time_s=time.perf_counter() - t0, worker=worker)
    try:
        from studies.run import run_scenario
        scenario, config, params = inputs_from_spec(point["spec"])
        result = run_scenario(scenario, config, params=params)
        series = compact_series(result.columns(), point["timeseries_dt"])
    except Exception as err:  # noqa: BLE001 - any failure of one run is that run's row
        return failure_record(point, type(err).__name__, _one_line(err),
                              wall_time_s=time.perf_counter() - t0, worker=worker)
    summary = dict(result.summary)
    ok = bool(summary.get("success"))
    summary["sweep"] = _sweep_block(point, "ok" if ok else "failed",
                                    None if ok else "SimulationFailure",
                                    str(summary.get("message", "")), False,
                                    time.perf_counter() - t0, worker,
                                    cpu=time.process_time() - c0)
    return dict(hash=point["hash"], summary=summary, series=series)


# --------------------------------------------------------------------------------------------
# time series storage


def compact_series(columns: Mapping[str, Sequence], dt: float) -> dict[str, np.ndarray]:
    """Every column as float32, sampled every ``dt`` s (0: all samples; the last kept);
    string columns become '<name>__codes' (uint16) + '<name>__labels'."""
    t = np.asarray(columns["t"], dtype=float)
    idx = np.arange(len(t))
    if dt > 0 and len(t) > 2:
        step = float(np.median(np.diff(t)))
        k = max(1, int(round(dt / step))) if step > 0 else 1
        idx = np.arange(0, len(t), k)
        if idx[-1] != len(t) - 1:
            idx = np.append(idx, len(t) - 1)
    out = {}
    for name, col in columns.items():
        a = np.asarray(col)[idx] if len(idx) else np.asarray(col)
        if a.dtype.kind in "fiub":
            out[name] = a.astype(np.float32)
        else:
            labels, codes = np.unique(a.astype(str), return_inverse=True)
            out[f"{name}__codes"] = codes.astype(np.uint16)
            out[f"{name}__labels"] = labels
    return out


def write_timeseries(path, series: Mapping[str, np.ndarray]) -> None:
    """Write a compact time series as a compressed .npz, atomically."""
    with io.atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **series)


def read_timeseries(path) -> dict[str, np.ndarray]:
    """Read a run's timeseries.npz: {column: array} (float32; string columns decoded)."""
    with np.load(path, allow_pickle=False) as z:
        raw = {k: z[k] for k in z.files}
    out = {}
    for name, a in raw.items():
        if name.endswith("__labels"):
            continue
        if name.endswith("__codes"):
            base = name[:-len("__codes")]
            out[base] = raw[f"{base}__labels"][a]
        else:
            out[name] = a
    return out


def run_dir(out_dir, hash_: str) -> Path:
    """OUT/runs/<hash>/."""
    return Path(out_dir) / "runs" / hash_


def load_summary(out_dir, hash_: str) -> dict | None:
    """The stored summary.json of a finished run with this hash, else None."""
    path = run_dir(out_dir, hash_) / "summary.json"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, ValueError, OSError):
        return None
    sweep = data.get("sweep") if isinstance(data, dict) else None
    if not isinstance(sweep, dict) or sweep.get("hash") != hash_:
        return None
    return data


def store_record(out_dir, record: Mapping[str, Any]) -> Path:
    """Write a record to OUT/runs/<hash>/: timeseries.npz, then summary.json (the marker)."""
    d = run_dir(out_dir, record["hash"])
    d.mkdir(parents=True, exist_ok=True)
    ts = d / "timeseries.npz"
    if record.get("series") is not None:
        write_timeseries(ts, record["series"])
    elif ts.exists():
        ts.unlink()                      # a stale series of an earlier (forced) run
    io.write_json(d / "summary.json", record["summary"])
    return d


def _clean_temporaries(d: Path) -> None:
    """Remove temp files left by a killed atomic write (io.atomic_path names them '.*')."""
    if d.is_dir():
        for p in d.glob(".*"):
            if p.is_file():
                p.unlink(missing_ok=True)


# --------------------------------------------------------------------------------------------
# the results table


@dataclass
class ResultsTable:
    """A tidy table: ``columns`` (names, in order) and ``rows`` (dicts; missing = None)."""
    columns: list
    rows: list

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> list:
        """The values of one column (None where missing)."""
        return [r.get(name) for r in self.rows]

    @property
    def input_columns(self) -> list:
        """The input columns: those before 'status'."""
        return self.columns[:self.columns.index("status")] if "status" in self.columns \
            else []

    def without(self, names: Iterable[str]) -> "ResultsTable":
        drop = set(names)
        cols = [c for c in self.columns if c not in drop]
        return ResultsTable(cols, [{c: r.get(c) for c in cols} for r in self.rows])

    def write_csv(self, path) -> None:
        """Write as CSV, atomically: floats by repr, missing as empty, bools as true/false."""
        import csv
        import io as _io
        buf = _io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([_cell(r.get(c)) for c in self.columns])
        io.write_text(path, buf.getvalue())

    def write_parquet(self, path) -> bool:
        """Write as Parquet (atomically) if pyarrow is importable; returns whether it did."""
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            return False
        arrays = {}
        for c in self.columns:
            vals = self.column(c)
            present = [v for v in vals if v is not None]
            if present and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               for v in present):
                arrays[c] = pa.array([None if v is None else float(v) for v in vals],
                                     type=pa.float64())
            else:
                arrays[c] = pa.array([None if v is None else _cell(v) for v in vals],
                                     type=pa.string())
        with io.atomic_path(path, suffix=".parquet") as tmp:
            pq.write_table(pa.table(arrays), str(tmp))
        return True

    @classmethod
    def read_csv(cls, path) -> "ResultsTable":
        """Read a results.csv: numeric columns as floats, empty cells as None."""
        import csv
        with open(path, newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        if not rows:
            raise UserError(f"{path}: empty results table")
        cols, body = rows[0], rows[1:]
        out = [dict() for _ in body]
        for j, c in enumerate(cols):
            cells = [r[j] if j < len(r) else "" for r in body]
            parsed = _parse_column(c, cells)
            for row, v in zip(out, parsed):
                row[c] = v
        return cls(cols, out)


_STRING_COLUMNS = {"strategy", "controller", "soil_model", "soil", "status", "error_type",
                   "message", "run_hash", "worker"}


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse_column(name: str, cells: list) -> list:
    if name in _STRING_COLUMNS:
        return [c if c != "" else None for c in cells]
    try:
        return [None if c == "" else float(c) for c in cells]
    except ValueError:
        return [{"true": True, "false": False}.get(c, c) if c != "" else None for c in cells]


def _scalar(v):
    if isinstance(v, (np.floating, np.integer)):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _flatten_into(out: dict, key: str, value) -> None:
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flatten_into(out, f"{key}_{k}", v)
    elif isinstance(value, (list, tuple)):
        if len(value) == 2 and key.endswith("_m"):
            out[f"{key[:-2]}_x_m"], out[f"{key[:-2]}_y_m"] = (_scalar(v) for v in value)
        else:
            for i, v in enumerate(value):
                _flatten_into(out, f"{key}_{i}", v)
    else:
        out[key] = _scalar(value)


def flatten_summary(summary: Mapping[str, Any]) -> dict:
    """The metric columns of a summary.json: joints.<j>.<m> -> '<j>_<m>', nested entries
    joined by '_', 2-vectors ending in _m -> '_x_m', '_y_m'; plus total_energy_J."""
    out = {}
    for key, value in summary.items():
        if key in _NOT_METRICS:
            continue
        if key == "joints" and isinstance(value, Mapping):
            for joint, metrics in value.items():
                for m, v in (metrics or {}).items():
                    out[f"{joint}_{m}"] = _scalar(v)
        else:
            _flatten_into(out, key, value)
    energies = [out.get(f"{j}_energy_J") for j in JOINTS]
    if all(isinstance(e, (int, float)) for e in energies):
        out["total_energy_J"] = float(sum(energies))
    return out


def row_from_summary(point: Mapping, summary: Mapping | None) -> dict:
    """One results row: the point's inputs, status columns, metrics, volatile columns."""
    row = dict(point["inputs"])
    if summary is None:
        row.update(status="pending", error_type=None, message=None, run_hash=point["hash"])
        return row
    sweep = summary.get("sweep", {})
    row.update(status=sweep.get("status"), error_type=sweep.get("error_type"),
               message=sweep.get("message"), run_hash=point["hash"])
    row.update(flatten_summary(summary))
    row.update(wall_time_s=_scalar(sweep.get("wall_time_s")),
               cpu_time_s=_scalar(sweep.get("cpu_time_s")),
               sim_wall_time_s=_scalar(summary.get("wall_time_s")),
               real_time_factor=_scalar(summary.get("real_time_factor")),
               worker=sweep.get("worker"))
    return row


def build_table(points: Sequence[Mapping], summaries: Mapping[str, Mapping | None],
                input_columns: Sequence[str]) -> ResultsTable:
    """The results table of ``points`` (grid order) from their summaries (hash -> summary or
    None for 'pending')."""
    rows = [row_from_summary(p, summaries.get(p["hash"])) for p in points]
    fixed = set(input_columns) | set(STATUS_COLUMNS) | set(VOLATILE_COLUMNS)
    extra = []
    known = set(METRIC_COLUMNS)
    for r in rows:
        for k in r:
            if k not in fixed and k not in known:
                known.add(k)
                extra.append(k)
    cols = [*input_columns, *STATUS_COLUMNS, *METRIC_COLUMNS, *extra, *VOLATILE_COLUMNS]
    return ResultsTable(cols, [{c: r.get(c) for c in cols} for r in rows])


def table_differences(a: ResultsTable, b: ResultsTable,
                      ignore: Iterable[str] = VOLATILE_COLUMNS) -> list[str]:
    """Differences between two results tables, ignoring the ``ignore`` columns (default the
    wall-time/worker columns); empty if they are equal (values compared exactly)."""
    a, b = a.without(ignore), b.without(ignore)
    diffs = []
    if a.columns != b.columns:
        diffs.append(f"columns differ: {sorted(set(a.columns) ^ set(b.columns))} "
                     f"or order differs")
    if len(a) != len(b):
        diffs.append(f"row counts differ: {len(a)} vs {len(b)}")
    for i, (ra, rb) in enumerate(zip(a.rows, b.rows)):
        for c in a.columns:
            va, vb = ra.get(c), rb.get(c)
            if va != vb and not (isinstance(va, float) and isinstance(vb, float)
                                 and math.isnan(va) and math.isnan(vb)):
                diffs.append(f"row {i} column {c}: {va!r} != {vb!r}")
    return diffs


def tables_equal(a: ResultsTable, b: ResultsTable,
                 ignore: Iterable[str] = VOLATILE_COLUMNS) -> bool:
    """Whether two results tables are equal apart from the ``ignore`` columns."""
    return not table_differences(a, b, ignore)


def load_table(out_dir) -> ResultsTable:
    """The results table of a sweep folder: rebuilt from study.json + runs/ if present, else
    read from results.csv.  UserError if the folder holds neither."""
    out = Path(out_dir)
    study_file = out / "study.json"
    if study_file.exists():
        try:
            meta = json.loads(study_file.read_text(encoding="utf-8"))
            points = meta["points"]
            cols = meta["input_columns"]
        except (ValueError, KeyError, OSError) as err:
            raise UserError(f"{study_file}: unreadable sweep description ({err})") from None
        return build_table(points, {p["hash"]: load_summary(out, p["hash"]) for p in points},
                           cols)
    if (out / "results.csv").exists():
        return ResultsTable.read_csv(out / "results.csv")
    raise UserError(f"{out}: not a sweep folder (no study.json or results.csv)")


def is_sweep_dir(path) -> bool:
    """Whether ``path`` holds a sweep (study.json or results.csv with a run_hash column)."""
    p = Path(path)
    if (p / "study.json").exists():
        return True
    csv_path = p / "results.csv"
    if csv_path.exists():
        with open(csv_path, encoding="utf-8") as fh:
            return "run_hash" in fh.readline().split(",")
    return False


# --------------------------------------------------------------------------------------------
# executors


def default_workers() -> int:
    """All usable cores."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _watch_driver(conn) -> None:  # pragma: no cover - runs in worker processes
    try:
        conn.recv()                      # nothing is ever sent: returns only by EOF
    except (EOFError, OSError):
        pass
    os._exit(3)


def _worker_init(conn) -> None:  # pragma: no cover - runs in worker processes
    """Local pool worker start: exit as soon as the driver goes away (its end of the pipe
    ``conn`` closes), even while a run is in progress."""
    threading.Thread(target=_watch_driver, args=(conn,), daemon=True,
                     name="vexcavator-driver-watch").start()


def _local_context():
    """forkserver (preloading the simulation modules once) where available, else spawn."""
    import multiprocessing as mp
    try:
        ctx = mp.get_context("forkserver")
    except ValueError:
        return mp.get_context("spawn")
    ctx.set_forkserver_preload(list(_PRELOAD))
    return ctx


# imported once in the forkserver, so that each worker starts with them (what run_scenario
# imports lazily; a missing one is skipped by multiprocessing); fem_soil.warm loads the
# compiled kernels, so that no worker loads them again on its first run
_PRELOAD = ("studies.run", "controller.trajectory", "controller.factory", "models.dynamics",
            "fem_soil.cache", "fem_soil.coupling", "fem_soil.warm")


def _execute_local(points, workers, on_record):
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool
    ctx = _local_context()
    alive_r, alive_w = ctx.Pipe(duplex=False)     # the workers' lifeline to the driver
    try:
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                 initializer=_worker_init, initargs=(alive_r,)) as pool:
            futures = {pool.submit(run_point, p): p for p in points}
            try:
                for fut in as_completed(futures):
                    point = futures[fut]
                    try:
                        record = fut.result()
                    except BrokenProcessPool as err:
                        record = failure_record(point, "WorkerDied", "a worker process died "
                                                f"({_one_line(err)})", transient=True)
                    except Exception as err:  # noqa: BLE001 - e.g. a pickling error
                        record = failure_record(point, type(err).__name__, _one_line(err),
                                                transient=True)
                    on_record(point, record)
            except BaseException:
                pool.shutdown(wait=False, cancel_futures=True)
                raise
    finally:
        alive_w.close()
        alive_r.close()


def _dask_client(scheduler):
    """(client, owned): a distributed.Client for an address (connected here) or as given."""
    try:
        from distributed import Client
    except ImportError:
        raise UserError("--scheduler: dask.distributed is not installed "
                        "(pip install 'dask[distributed]')") from None
    if isinstance(scheduler, Client):
        return scheduler, False
    try:
        return Client(scheduler, timeout="20s"), True
    except (OSError, TimeoutError, ValueError) as err:
        raise UserError(f"--scheduler {scheduler}: cannot connect ({_one_line(err)})") \
            from None


def _execute_dask(points, client, on_record):
    from distributed import as_completed
    futures = {}
    for p in points:
        fut = client.submit(run_point, p, pure=False,
                            key=f"vexcavator-run-{p['hash'][:16]}-{os.urandom(4).hex()}")
        futures[fut.key] = (fut, p)
    try:
        for fut in as_completed([f for f, _ in futures.values()]):
            point = futures[fut.key][1]
            try:
                record = fut.result()
            except Exception as err:  # noqa: BLE001 - KilledWorker, lost scheduler, ...
                record = failure_record(point, type(err).__name__, _one_line(err),
                                        transient=True)
            on_record(point, record)
            fut.release()
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise


# --------------------------------------------------------------------------------------------
# the sweep driver


@dataclass
class SweepOutcome:
    """What a sweep did: the table, counts (unique runs), the files written, the wall time."""
    out_dir: Path
    table: ResultsTable
    n_points: int
    n_run: int
    n_skipped: int
    n_ok: int
    n_failed: int
    n_transient: int
    wall_time_s: float
    figures: list = field(default_factory=list)


def warm_cache(points: Sequence[Mapping], log: Callable[[str], None] | None = None) -> int:
    """Build (or check) every distinct FE soil reduction the points need, in this process;
    returns the number of distinct reductions.  A failing build is left to the runs (each
    then fails with the same message)."""
    from fem_soil import cache
    from fem_soil.reduction import DEFAULT_DAMPING_RATIO
    from studies.run import soil_material
    seen = {}
    for p in points:
        scenario, config, params = inputs_from_spec(p["spec"])
        if config.soil_model == "none":
            continue
        spec = soil_block_spec(scenario, config, params)
        material = soil_material(scenario, config)
        key = cache.cache_key(spec, material, config.n_modes, DEFAULT_DAMPING_RATIO)
        seen.setdefault(key, (spec, material, config.n_modes))
    for i, (key, (spec, material, n_modes)) in enumerate(seen.items()):
        t0 = time.perf_counter()
        try:
            body = cache.reduced_soil(spec, material, n_modes=n_modes)
        except Exception as err:  # noqa: BLE001
            if log:
                log(f"FE soil {i + 1}/{len(seen)}: build failed ({_one_line(err)}); "
                    f"the runs needing it will fail")
            continue
        if log and not body.from_cache:
            log(f"FE soil {i + 1}/{len(seen)}: built in {time.perf_counter() - t0:.1f} s "
                f"(E = {material.E:g} Pa, h_fine = {spec.h_fine:g} m, {n_modes} modes)")
    return len(seen)


def _needs_run(summary: Mapping | None, force: bool, retry_failed: bool) -> bool:
    if force or summary is None:
        return True
    sweep = summary["sweep"]
    if sweep.get("transient"):
        return True
    return retry_failed and sweep.get("status") != "ok"


def _run_points(todo, out, points, summaries, cols, counts, name, workers, client, progress):
    """Execute ``todo`` (locally or on ``client``), storing each record as it arrives and
    rewriting the interim table every TABLE_WRITE_INTERVAL s and at the end."""
    from tqdm import tqdm
    table_path = out / "results.csv"
    last_write = [0.0]

    def write_table():
        build_table(points, summaries, cols).write_csv(table_path)
        last_write[0] = time.perf_counter()

    def on_record(point, record):
        store_record(out, record)
        summaries[point["hash"]] = load_summary(out, point["hash"])   # as a restart reads it
        meta = record["summary"]["sweep"]
        counts["transient" if meta["transient"] else
               ("ok" if meta["status"] == "ok" else "failed")] += 1
        bar.update(1)
        bar.set_postfix(ok=counts["ok"], failed=counts["failed"] + counts["transient"],
                        refresh=False)
        if time.perf_counter() - last_write[0] > TABLE_WRITE_INTERVAL:
            write_table()

    write_table()
    if not todo:
        return
    bar = tqdm(total=len(todo), desc=f"sweep {name}", unit="run", file=sys.stderr,
               disable=(not sys.stderr.isatty()) if progress is None else not progress,
               dynamic_ncols=True)
    try:
        if client is not None:
            _execute_dask(todo, client, on_record)
        else:
            _execute_local(todo, min(workers or default_workers(), len(todo)), on_record)
    finally:
        bar.close()
        write_table()


def run_sweep(study: Study, out_dir, *, workers: int | None = None, scheduler=None,
              force: bool = False, retry_failed: bool = False, progress: bool | None = None,
              figures: bool = True, log: Callable[[str], None] | None = None) -> SweepOutcome:
    """Run every point of ``study`` not yet finished in ``out_dir``; returns a SweepOutcome.

    workers: local processes (default all cores; ignored with a scheduler); scheduler: a Dask
    scheduler address or a distributed.Client; force: recompute finished runs; retry_failed:
    recompute failed ones; progress: tqdm bar on stderr (None: only on a terminal); figures:
    draw the sweep figures into OUT/figures; log: a callable for one-line notes (default
    stderr).  Writes OUT/study.json, OUT/runs/<hash>/, OUT/results.csv (+ .parquet).
    """
    t_start = time.perf_counter()
    log = log if log is not None else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise UserError(f"workers: expected an integer >= 1, got {workers!r}")
    out = Path(out_dir)
    points = study.points()
    cols = list(study.input_columns)
    io.write_json(out / "study.json", dict(
        study=study.to_dict(), code_version=points[0]["code_version"] if points else None,
        input_columns=cols, format=SWEEP_FORMAT,
        points=[dict(index=p["index"], inputs=p["inputs"], hash=p["hash"]) for p in points]))
    unique = {}
    for p in points:
        unique.setdefault(p["hash"], p)
    summaries = {h: load_summary(out, h) for h in unique}
    todo = [p for h, p in unique.items() if _needs_run(summaries[h], force, retry_failed)]
    n_skipped = len(unique) - len(todo)
    log(f"sweep {study.name}: {len(points)} points, {len(todo)} to run, {n_skipped} finished "
        f"(skipped)")
    for p in todo:
        _clean_temporaries(run_dir(out, p["hash"]))
        if not force and summaries[p["hash"]] is not None:
            summaries[p["hash"]] = None         # shown as pending until it is re-run
    table_path = out / "results.csv"
    counts = dict(ok=0, failed=0, transient=0)
    client, own_client = (None, False)
    if todo and scheduler is not None:
        client, own_client = _dask_client(scheduler)      # fail early, before warming
    try:
        if todo:
            warm_cache(todo, log)
        _run_points(todo, out, points, summaries, cols, counts, study.name, workers, client,
                    progress)
    finally:
        if own_client:
            client.close()
    # the final table, rebuilt from the per-run files exactly as after a restart
    table = build_table(points, {h: load_summary(out, h) for h in unique}, cols)
    table.write_csv(table_path)
    table.write_parquet(out / "results.parquet")
    drawn = []
    if figures:
        from studies import sweep_figures
        drawn = sweep_figures.draw_sweep_figures(table, out / "figures")
    statuses = table.column("status")
    return SweepOutcome(out_dir=out, table=table, n_points=len(points), n_run=len(todo),
                        n_skipped=n_skipped, n_ok=statuses.count("ok"),
                        n_failed=statuses.count("failed"), n_transient=counts["transient"],
                        wall_time_s=time.perf_counter() - t_start, figures=drawn)


def report_from_dir(out_dir) -> list[Path]:
    """Redraw every sweep figure of ``out_dir`` from its stored results (no simulation);
    returns the figure paths (in OUT/figures)."""
    from studies import sweep_figures
    out = Path(out_dir)
    return sweep_figures.draw_sweep_figures(load_table(out), out / "figures")


# --------------------------------------------------------------------------------------------
# command line


def _positive_int(text):
    """argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the sweep flags to ``parser`` (e.g. an argparse subparser); returns it."""
    g = parser.add_argument_group("study (each flag replaces the study file's key)")
    g.add_argument("--study", metavar="FILE", help="TOML study file (see studies/sweep.py)")
    g.add_argument("--name", help="study name (labels, progress bar)")
    g.add_argument("--strategy", metavar="LIST",
                   help=f"base dig(s): {', '.join(STRATEGIES)} (Table 4 scenario 1 / 3)")
    g.add_argument("--soil", metavar="LIST", help="soil(s): sand,clay")
    g.add_argument("--depth", metavar="VALUES",
                   help="depth of H below the ground, m: a,b,c or start:stop:count")
    g.add_argument("--controller", metavar="LIST", help=", ".join(CONTROLLERS))
    g.add_argument("--soil-model", metavar="LIST", help=", ".join(SOIL_MODELS))
    g.add_argument("--param", action="append", metavar="NAME=VALUES", default=None,
                   help="a numeric parameter by dotted name, e.g. soil.E=8e6,10e6 or "
                        "mesh.h_fine=0.05 (repeatable)")
    g.add_argument("--timeseries-dt", metavar="S", help="s between stored time-series "
                   "samples (0 = every step; default 0.005)")
    e = parser.add_argument_group("execution")
    e.add_argument("--out", default="results/sweep", metavar="DIR",
                   help="output folder (default results/sweep)")
    e.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                   help="local worker processes (default: all cores)")
    e.add_argument("--scheduler", metavar="ADDRESS", help="run on a Dask distributed "
                   "scheduler, e.g. tcp://10.0.0.5:8786")
    e.add_argument("--force", action="store_true", help="recompute finished runs")
    e.add_argument("--retry-failed", action="store_true", help="recompute failed runs")
    e.add_argument("--dry-run", action="store_true", help="list the points, run nothing")
    e.add_argument("--no-figures", action="store_true", help="do not draw figures")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def study_from_args(args: argparse.Namespace) -> Study:
    """The study of parsed sweep flags (study file first, then the flags over it)."""
    study = Study.from_toml(args.study) if getattr(args, "study", None) else Study()
    changes: dict[str, Any] = {}
    for key in ("name", "strategy", "soil", "depth", "controller"):
        value = getattr(args, key, None)
        if value is not None:
            changes[key] = value
    if getattr(args, "soil_model", None) is not None:
        changes["soil_model"] = args.soil_model
    if getattr(args, "timeseries_dt", None) is not None:
        changes["timeseries_dt"] = _parse_number_text("--timeseries-dt", args.timeseries_dt)
    if getattr(args, "param", None):
        params = {}
        for item in args.param:
            name, sep, values = item.partition("=")
            if not sep or not name.strip():
                raise UserError(f"--param {item!r}: expected NAME=VALUES, e.g. soil.E=8e6,10e6")
            if name.strip() in params:
                raise UserError(f"--param {name.strip()}: given twice")
            params[name.strip()] = values
        changes["param"] = tuple(params.items())
    return study.replace(**changes) if changes else study


def run_sweep_from_args(args: argparse.Namespace) -> int:
    """Run the sweep described by parsed flags; prints a summary line.

    Exit code: 0 when every point has a stored result (failed runs included: they are
    results), 1 when some runs failed for a transient reason (re-run the command), 2 on bad
    input (raised as UserError for the caller to report).
    """
    study = study_from_args(args)
    if args.scheduler and args.workers is not None:
        raise UserError("--workers: not used with --scheduler (the cluster has its workers)")
    if args.dry_run:
        points = study.points()
        out = Path(args.out)
        cols = study.input_columns
        print("index  hash          state     " + "  ".join(cols))
        for p in points:
            s = load_summary(out, p["hash"])
            state = "pending" if s is None else s["sweep"]["status"]
            print(f"{p['index']:5d}  {p['hash'][:12]}  {state:8s}  "
                  + "  ".join(_fmt(p["inputs"][c]) for c in cols))
        return 0
    outcome = run_sweep(study, args.out, workers=args.workers, scheduler=args.scheduler,
                        force=args.force, retry_failed=args.retry_failed,
                        progress=False if args.no_progress else None,
                        figures=not args.no_figures)
    print(f"sweep {study.name}: {outcome.n_points} points, {outcome.n_run} run, "
          f"{outcome.n_skipped} skipped; ok {outcome.n_ok}, failed {outcome.n_failed}"
          + (f" ({outcome.n_transient} transient: re-run to retry)" if outcome.n_transient
             else "")
          + f"; {outcome.wall_time_s:.1f} s; results in {outcome.out_dir / 'results.csv'}")
    return 1 if outcome.n_transient else 0


def _fmt(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise UserError(message)


def main(argv=None) -> int:
    """``python -m studies.sweep [flags]`` (the same flags as ``vexcavator sweep``)."""
    from studies.errors import user_error_types
    parser = add_sweep_arguments(_Parser(prog="python -m studies.sweep",
                                         description="Parameter sweep of the excavator dig."))
    try:
        return run_sweep_from_args(parser.parse_args(argv))
    except user_error_types() as err:
        print(f"sweep: error: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("sweep: interrupted (finished runs are kept; re-run to continue)",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    # run the importable module's main, so that run_point pickles as studies.sweep.run_point
    from studies.sweep import main as _main
    sys.exit(_main())
