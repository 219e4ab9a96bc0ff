"""Scenario files: YAML in, a frozen `Scenario` of numpy arrays out (docs/scenarios.md).

    scenario = load_scenario("scenarios/paper.yaml")
    scenario.cars.start        # (m, 3) x, y, theta
    scenario.boids.start       # (n, 2)
    scenario.boids.swarm_index # (n,) which swarm each boid belongs to

Every per-agent quantity is an array over agents (per-car gains `(m, ...)`, per-boid gains
`(n, ...)`), so the controller never loops over agents. Arrays are read-only. Every invalid
input raises `ScenarioError` naming the file and the key path; nothing is partially loaded.
Generated swarms depend only on their own `seed`, `count`, `center`, `spread` and radius.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import ScenarioError
from .faults import SENSOR_CHANNELS, Faults, SensorNoise
from .kinds import DEFAULT_ENGINE, ENGINES, KINDS

MODES = ("exact", "paper")
MAPPINGS = ("plain", "inverse-dynamics", "ackermann")
DEFAULT_MAPPING = "inverse-dynamics"
STEERING_LIMITS = ("none", "clip")
FRONT_WHEELS = ("caster", "steered")
# physics.boid_coupling: the boids are integrated over the control period with the cars held at
# its start (period), or over each physics step with the cars where MuJoCo has them (substep)
BOID_COUPLINGS = ("period", "substep")
MAX_BOIDS = 20000
MAX_CARS = 200
MAX_STEPS = 5_000_000
MAX_SUBSTEPS = 10_000  # physics steps per control step (dt / physics.timestep)
DEFAULT_TIMESTEP = 0.002  # physics.timestep's default: the largest step <= this dividing dt
INTEGRATION_METHODS = ("dopri5", "rk4")
_NAME_OK = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-.")


def _readonly(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array



DEFAULT_WIDTH_FRACTION = 0.25  # default w = this fraction of r_c - 2 max rb (docs/math.md)


def default_width(radius: float, largest_boid_radius: float) -> float:
    """The default `interaction_width`: DEFAULT_WIDTH_FRACTION of the gap between the
    radius and the closest possible pair, r_c - 2 max rb, so the switch always fits."""
    return DEFAULT_WIDTH_FRACTION * (radius - 2.0 * largest_boid_radius)

@dataclass(frozen=True)
class Cars:
    """The m cars, one row per car (docs/math.md: the state and the Lyapunov function)."""

    names: tuple[str, ...]
    start: np.ndarray  # (m, 3) x, y, theta of the disk centre
    target: np.ndarray  # (m, 3) p_k1, p_k2, p_k3
    length: np.ndarray  # (m,) L
    width: np.ndarray  # (m,) l
    clearance: np.ndarray  # (m, 2) eps1, eps2
    wheelbase: np.ndarray  # (m,) P
    v_max: np.ndarray  # (m,)
    phi_max: np.ndarray  # (m,)
    mass: np.ndarray  # (m,) total mass used to build the MJCF
    target_tolerance: np.ndarray  # (m,)
    heading_tolerance: np.ndarray  # (m,) rad, the `orientations_reached` claim
    tau: np.ndarray  # (m, 4) walls: left, bottom, right, top (WV_k1..WV_k4)
    varphi: np.ndarray  # (m,) car-car, phi_kl = varphi_k for every l
    xi: np.ndarray  # (m, 2) speed and yaw-rate bounds
    delta: np.ndarray  # (m, 2) damping of v and w
    radius: np.ndarray  # (m,) rv = sqrt((2 eps1 + L)^2 + (2 eps2 + l)^2) / 2
    w_max: np.ndarray  # (m,) v_max tan(phi_max) / P

    @property
    def count(self) -> int:
        return len(self.names)


@dataclass(frozen=True)
class Boids:
    """All boids of all swarms, one row per boid; `swarm_index` says which swarm."""

    swarm_names: tuple[str, ...]
    swarm_index: np.ndarray  # (n,) int
    start: np.ndarray  # (n, 2)
    radius: np.ndarray  # (n,) rb
    gamma: np.ndarray  # (n,)
    eta: np.ndarray  # (n, 4) walls: left, bottom, right, top (WB_i1..WB_i4)
    beta: np.ndarray  # (n,) boid-boid, beta_ij = beta_i for every j
    sigma: np.ndarray  # (n,) boid-car, sigma_ik = sigma_i for every k
    alpha: np.ndarray  # (n, 2)

    @property
    def count(self) -> int:
        return len(self.swarm_index)


@dataclass(frozen=True)
class Physics:
    """MuJoCo-only settings (docs/model.md): physics timestep, front axle, tyre friction, and
    `barrier_guard`, the fraction of v_max and w_max that a held control period may not use
    up (0: off; actuation.BarrierGuard)."""

    timestep: float = 0.002
    front_wheels: str = "caster"
    friction: float = 1.0
    faults: Faults = field(default_factory=Faults)  # physics.faults, all off by default
    barrier_guard: float = 0.0
    boid_coupling: str = "period"  # how the cars enter the boids' law (BOID_COUPLINGS)


@dataclass(frozen=True)
class Integration:
    """How every ODE of a run is integrated inside a control period (`integration:`; see
    docs/numerics.md): `dopri5`, an embedded Dormand-Prince 5(4) pair whose steps are sized
    by its error estimate against `atol + rtol |y|` (the default), or `rk4`, one classic RK4
    step per period that halves itself only on a domain exit or (exact mode) a rise of L."""

    method: str = "dopri5"
    rtol: float = 1e-6
    atol: float = 1e-8


@dataclass(frozen=True)
class ControllerSpec:
    """Which controller drives the cars (`controller.kind`, `controller.params`) and which
    implementation of the LbCS equations evaluates L and the boid law (`controller.engine`)."""

    kind: str = "lbcs"
    engine: str = DEFAULT_ENGINE
    params: tuple[tuple[str, float], ...] = ()  # (name, value), every parameter of the kind

    def param(self, name: str) -> float:
        return dict(self.params)[name]


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    description: str
    width: float  # b1
    height: float  # b2
    duration: float
    dt: float
    record_period: float
    mode: str
    mapping: str
    cars: Cars
    boids: Boids
    physics: Physics = field(default_factory=Physics)
    interaction_radius: float | None = None  # boid-boid cut-off (a change to the model)
    interaction_width: float | None = None  # width of its switch (0: the shifted truncation)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    raw: Any = field(default=None, repr=False, compare=False)  # the validated input mapping
    steering_limit: str = "none"  # `controller.steering_limit`: none (the paper) | clip
    integration: Integration = field(default_factory=Integration)

    @property
    def steps(self) -> int:
        return round(self.duration / self.dt)

    def with_mode(self, mode: str) -> Scenario:
        return replace(self, mode=mode, raw=self._raw_with(("controller", "mode"), mode))

    def with_mapping(self, mapping: str) -> Scenario:
        return replace(self, mapping=mapping, raw=self._raw_with(("mapping",), mapping))

    def with_steering_limit(self, limit: str) -> Scenario:
        """The same scenario with `controller.steering_limit` set (none | clip)."""
        if limit not in STEERING_LIMITS:
            raise ValueError(f"steering_limit: expected one of {', '.join(STEERING_LIMITS)}, "
                             f"got {limit!r}")
        return replace(self, steering_limit=limit,
                       raw=self._raw_with(("controller", "steering_limit"), limit))

    def with_integration(self, method: str | None = None, rtol: float | None = None,
                         atol: float | None = None) -> Scenario:
        """The same scenario with `integration` keys replaced (None keeps a key)."""
        current = self.integration
        new = Integration(method=method or current.method,
                          rtol=current.rtol if rtol is None else rtol,
                          atol=current.atol if atol is None else atol)
        raw = self._raw_with(("integration",), {"method": new.method, "rtol": new.rtol,
                                                "atol": new.atol})
        return replace(self, integration=new, raw=raw)

    def with_timestep(self, timestep: float) -> Scenario:
        """The same scenario with `physics.timestep` replaced (it must divide time.dt)."""
        return replace(self, physics=replace(self.physics, timestep=timestep),
                       raw=self._raw_with(("physics", "timestep"), timestep))

    def with_controller(self, kind: str) -> Scenario:
        """The same scenario driven by controller `kind` with that kind's default parameters
        (`--controller`); raises ScenarioError for an unknown kind."""
        spec = _Validator(self.source).controller_spec({"kind": kind})
        raw = self._raw_with(("controller", "kind"), kind)
        if isinstance(raw, dict):
            raw["controller"].pop("params", None)
        return replace(self, controller=spec, raw=raw)

    def _raw_with(self, path: tuple[str, ...], value: Any) -> Any:
        """A copy of `raw` with the key `path` set (so `raw` keeps describing the scenario)."""
        if not isinstance(self.raw, dict):
            return self.raw
        raw = copy.deepcopy(self.raw)
        section = raw
        for key in path[:-1]:
            section = section.setdefault(key, {})
        section[path[-1]] = value
        return raw


# ---------------------------------------------------------------------------------------------
# Public entry points


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate one scenario file; raises ScenarioError (exit 2) on any bad input."""
    path = Path(path)
    return parse_scenario(read_scenario_text(path), str(path), default_name=path.stem)


def read_scenario_text(path: str | Path) -> str:
    """The file's text, or a ScenarioError naming it (missing, a folder, unreadable, not
    UTF-8)."""
    source = str(path)
    try:
        return Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(source, "", "no such file") from None
    except IsADirectoryError:
        raise ScenarioError(source, "", "is a folder: expected a scenario file (.yaml)") from None
    except PermissionError:
        raise ScenarioError(source, "", "cannot read: permission denied") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(source, "", f"cannot read: {err.__class__.__name__}") from None


_LIBYAML_LOADER = getattr(yaml, "CSafeLoader", None)  # None where PyYAML lacks libyaml


def load_yaml(text: str) -> Any:
    """YAML text as the plain data `yaml.safe_load` makes of it, parsed by libyaml where
    PyYAML was built with it (the same constructor, about 8x faster: `list` reads every
    bundled scenario). Text libyaml refuses is read again by PyYAML's own parser, whose
    errors, with their line, are the ones raised. libyaml reads a few texts PyYAML's parser
    refuses (a tab after a key's colon), as the data they spell."""
    if _LIBYAML_LOADER is not None:
        try:
            return yaml.load(text, Loader=_LIBYAML_LOADER)
        except Exception:  # refused: PyYAML's own parser reads it again and says why
            pass
    return yaml.safe_load(text)


def parse_scenario(text: str, source: str, default_name: str = "scenario") -> Scenario:
    """Validate scenario text (YAML) into a Scenario."""
    return scenario_from_dict(load_scenario_data(text, source), source, default_name)


def load_scenario_data(text: str, source: str) -> Any:
    """Scenario text (YAML) as its plain data, not yet validated (a study edits and validates
    it); a text that is not YAML, or empty, raises ScenarioError naming `source`."""
    try:
        raw = load_yaml(text)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = f"line {mark.line + 1}" if mark is not None else "somewhere"
        problem = err.problem or err.context or "invalid YAML"
        if isinstance(err, yaml.constructor.ConstructorError):
            # e.g. a !!python/object tag: the safe loader builds plain data only
            raise ScenarioError(source, "", f"YAML error at {line}: {problem} (only plain "
                                "YAML data is read)") from None
        raise ScenarioError(source, "", f"YAML syntax error at {line}: {problem}") from None
    except yaml.YAMLError as err:
        first = (str(err).strip().splitlines() or [err.__class__.__name__])[0]
        raise ScenarioError(source, "", f"YAML error: {first}") from None
    except RecursionError:
        raise ScenarioError(source, "", "YAML nested too deeply") from None
    except (ValueError, TypeError, AttributeError, OverflowError, IndexError, KeyError) as err:
        # PyYAML's constructors raise these for well-formed but impossible scalars:
        # `2001-13-45` (a date), `!!float abc`, `!!int abc`, an integer of > 4300 digits.
        first = (str(err).strip().splitlines() or [""])[0][:200]
        raise ScenarioError(source, "", f"YAML value cannot be read: {err.__class__.__name__}"
                            + (f": {first}" if first else "")) from None
    if raw is None:
        raise ScenarioError(source, "", "empty scenario")
    return raw


def scenario_from_dict(raw: Any, source: str, default_name: str = "scenario") -> Scenario:
    """Validate an already parsed mapping (used by sweeps that edit key paths)."""
    try:
        return _Validator(source).scenario(raw, default_name)
    except RecursionError:
        raise ScenarioError(source, "", "nested too deeply") from None


# ---------------------------------------------------------------------------------------------
# Validation


_TOP_KEYS = {"name", "description", "workspace", "time", "controller", "mapping", "cars", "swarms",
             "physics", "integration"}
_FAULT_KEYS = {"sensor_noise", "actuation_delay", "actuation_noise", "mass_error",
               "inertia_error", "friction", "boid_speed_factor", "seed"}
_CAR_KEYS = {"name", "start", "target", "length", "width", "clearance", "wheelbase", "v_max",
             "phi_max", "mass", "target_tolerance", "heading_tolerance", "gains"}
_CAR_GAINS = {"tau", "varphi", "xi", "delta"}
_SWARM_KEYS = {"name", "radius", "positions", "count", "center", "spread", "seed", "gains"}
_SWARM_GAINS = {"gamma", "eta", "beta", "sigma", "alpha"}
_CAR_DEFAULTS = {"length": 1.6, "width": 1.2, "clearance": [0.1, 0.05], "v_max": 1.0,
                 "phi_max": 0.785, "mass": 1.0, "target_tolerance": 0.5,
                 "heading_tolerance": 0.1}
_CAR_GAIN_DEFAULTS = {"tau": 0.05, "varphi": 0.1, "xi": 0.01, "delta": 10.0}
_SWARM_GAIN_DEFAULTS = {"gamma": 0.01, "eta": 0.1, "beta": 0.1, "sigma": 20.0, "alpha": 1.0}


class _Validator:
    """Walks the raw YAML tree; every check names `source` and the key path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key_path: str, message: str) -> ScenarioError:
        return ScenarioError(self.source, key_path, message)

    # -- primitive readers -------------------------------------------------------------------

    def mapping(self, value: Any, key_path: str, allowed: set[str], required: set[str]) -> dict:
        if not isinstance(value, dict):
            raise self.fail(key_path or "(top level)", f"expected a mapping, got {_kind(value)}")
        for key in value:
            if not isinstance(key, str):
                raise self.fail(key_path or "(top level)",
                                f"key {_short_repr(key)} is not a string")
        unknown = sorted(set(value) - allowed)
        if unknown:
            shown = _key_text(unknown[0])
            where = f"{key_path}.{shown}" if key_path else shown
            raise self.fail(where, f"unknown key (allowed: {', '.join(sorted(allowed)) or 'none'})")
        missing = sorted(required - set(value))
        if missing:
            where = f"{key_path}.{missing[0]}" if key_path else missing[0]
            raise self.fail(where, "missing required key")
        return value

    def number(self, value: Any, key_path: str, *, positive: bool = False,
               nonnegative: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key_path, f"expected a number, got {_kind(value)}"
                            + _exponent_hint(value))
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            raise self.fail(key_path, "must be finite, got an integer too large for a "
                            "float") from None
        if not math.isfinite(number):
            raise self.fail(key_path, f"must be finite, got {number}")
        if positive and number <= 0:
            raise self.fail(key_path, f"must be > 0, got {number:g}")
        if nonnegative and number < 0:
            raise self.fail(key_path, f"must be >= 0, got {number:g}")
        return number

    def integer(self, value: Any, key_path: str, *, minimum: int, maximum: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key_path, f"expected an integer, got {_kind(value)}")
        if not minimum <= value <= maximum:
            shown = value if abs(value) < 2 ** 64 else _kind(value)
            raise self.fail(key_path, f"must be in [{minimum}, {maximum}], got {shown}")
        return value

    def vector(self, value: Any, key_path: str, length: int, **checks: bool) -> list[float]:
        if not isinstance(value, list) or len(value) != length:
            raise self.fail(key_path, f"expected a list of {length} numbers, got {_kind(value)}")
        return [self.number(item, f"{key_path}[{i}]", **checks) for i, item in enumerate(value)]

    def gain(self, value: Any, key_path: str, size: int, *, positive: bool = False) -> list[float]:
        """A scalar applies to all `size` entries; a list must have exactly `size`."""
        checks = {"positive": True} if positive else {"nonnegative": True}
        if isinstance(value, list):
            return self.vector(value, key_path, size, **checks)
        return [self.number(value, key_path, **checks)] * size

    def name(self, value: Any, key_path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key_path, f"expected a non-empty string, got {_kind(value)}")
        if not _name_ok(value):
            raise self.fail(key_path, f"{value[:40]!r}: use 1-64 letters, digits, '_', '-', '.'"
                            " (not starting with '.')")
        return value

    def choice(self, value: Any, key_path: str, options: tuple[str, ...]) -> str:
        if not isinstance(value, str) or value not in options:
            raise self.fail(key_path, f"expected one of {', '.join(options)}, got {_kind(value)}")
        return value

    # -- sections ------------------------------------------------------------------------------

    def scenario(self, raw: Any, default_name: str) -> Scenario:
        top = self.mapping(raw, "", _TOP_KEYS, {"workspace", "time", "cars"})
        if "name" in top:
            name = self.name(top["name"], "name")
        else:
            name = default_name if _name_ok(default_name) else "scenario"
        description = top.get("description", "")
        if not isinstance(description, str):
            raise self.fail("description", f"expected a string, got {_kind(description)}")
        workspace = self.mapping(top["workspace"], "workspace", {"width", "height"},
                                 {"width", "height"})
        width = self.number(workspace["width"], "workspace.width", positive=True)
        height = self.number(workspace["height"], "workspace.height", positive=True)
        time = self.mapping(top["time"], "time", {"duration", "dt", "record_period"},
                            {"duration", "dt"})
        duration = self.number(time["duration"], "time.duration", positive=True)
        dt = self.number(time["dt"], "time.dt", positive=True)
        if dt > duration:
            raise self.fail("time.dt", f"must not exceed time.duration ({duration:g})")
        if duration / dt > MAX_STEPS:
            raise self.fail("time", f"{duration / dt:.3g} steps (duration/dt) exceeds the limit "
                            f"of {MAX_STEPS:.0e}; raise dt or shorten the run")
        record_period = self.number(time.get("record_period", max(dt, duration / 5000)),
                                    "time.record_period", positive=True)
        if record_period < dt:
            raise self.fail("time.record_period", f"must be >= time.dt ({dt:g})")
        controller = self.mapping(top.get("controller", {}), "controller",
                                  {"mode", "interaction_radius", "interaction_width", "kind",
                                   "engine", "params", "steering_limit"}, set())
        spec = self.controller_spec(controller)
        params = dict(spec.params)
        if spec.kind == "lbcs" and params.get("escape_around", 0) > 0 \
                and not params.get("escape", 0) > 0:
            raise self.fail("controller.params.escape_around",
                            "needs controller.params.escape (the sub-goals it places)")
        mode = self.choice(controller.get("mode", "exact"), "controller.mode", MODES)
        interaction_radius = None
        if controller.get("interaction_radius") is not None:
            interaction_radius = self.number(controller["interaction_radius"],
                                             "controller.interaction_radius", positive=True)
        given = controller.get("params")
        preset = given.get("preset") if isinstance(given, dict) else None
        preset_steering = KINDS[spec.kind].preset_steering
        default_limit = preset_steering.get(preset, "none") if isinstance(preset, str) \
            else "none"  # a malformed preset is named by the params' own check
        steering_limit = self.choice(controller.get("steering_limit", default_limit),
                                     "controller.steering_limit", STEERING_LIMITS)
        mapping = self.choice(top.get("mapping", DEFAULT_MAPPING), "mapping", MAPPINGS)
        physics = self.physics(top.get("physics", {}), dt)
        integration = self.integration(top.get("integration", {}))
        cars = self.cars(top["cars"], width, height)
        if mapping == "ackermann":
            self.check_ackermann(top.get("physics", {}), cars)
        boids = self.swarms(top.get("swarms", []), width, height)
        self.check_start_overlaps(cars, boids)
        if interaction_radius is not None and boids.count and \
                interaction_radius <= 2 * float(boids.radius.max()):
            raise self.fail("controller.interaction_radius",
                            f"must exceed twice the largest boid radius "
                            f"({2 * float(boids.radius.max()):g}) so that no overlap is cut off")
        interaction_width = self.interaction_width(controller, interaction_radius, boids)
        return Scenario(name=name, source=self.source, description=description.strip(),
                        width=width, height=height, duration=duration, dt=dt,
                        record_period=record_period, mode=mode, mapping=mapping, cars=cars,
                        boids=boids, physics=physics, interaction_radius=interaction_radius,
                        interaction_width=interaction_width, controller=spec,
                        raw=copy.deepcopy(raw), steering_limit=steering_limit,
                        integration=integration)

    def interaction_width(self, controller: dict, radius: float | None,
                          boids: Boids) -> float | None:
        """`controller.interaction_width` w of the cut-off's switch (cutoff.py): 0 <= w <
        r_c - 2 max rb, so the switch never reaches a pair that can touch; 0 keeps the
        shifted truncation; absent, `default_width`. None without a radius."""
        given = controller.get("interaction_width")
        if radius is None:
            if given is not None:
                raise self.fail("controller.interaction_width",
                                "needs controller.interaction_radius")
            return None
        largest = float(boids.radius.max()) if boids.count else 0.0
        if given is None:
            return default_width(radius, largest)
        width = self.number(given, "controller.interaction_width", nonnegative=True)
        if width >= radius - 2 * largest:
            raise self.fail("controller.interaction_width",
                            f"must be below interaction_radius - twice the largest boid radius "
                            f"({radius - 2 * largest:g}) so the switch never reaches a pair "
                            f"that can touch, got {width:g}")
        return width

    def integration(self, raw: Any) -> Integration:
        """`integration: {method, rtol, atol}`: a known method, 0 < rtol < 0.1, atol > 0."""
        section = self.mapping(raw, "integration", {"method", "rtol", "atol"}, set())
        default = Integration()
        method = self.choice(section.get("method", default.method), "integration.method",
                             INTEGRATION_METHODS)
        rtol = self.number(section.get("rtol", default.rtol), "integration.rtol", positive=True)
        if not 1e-13 <= rtol < 0.1:
            raise self.fail("integration.rtol", f"must be in [1e-13, 0.1), got {rtol:g}")
        atol = self.number(section.get("atol", default.atol), "integration.atol", positive=True)
        return Integration(method=method, rtol=rtol, atol=atol)

    def controller_spec(self, section: dict) -> ControllerSpec:
        """`controller.kind`, `.engine` and `.params`: every parameter is one the kind declares
        (scenario/kinds.py), a number at or above its minimum."""
        kind_name = self.choice(section.get("kind", "lbcs"), "controller.kind", tuple(KINDS))
        kind = KINDS[kind_name]
        engine = self.choice(section.get("engine", DEFAULT_ENGINE), "controller.engine", ENGINES)
        allowed = set(kind.params) | ({"preset"} if kind.presets else set())
        raw = self.mapping(section.get("params", {}), "controller.params", allowed, set())
        preset: dict[str, float] = {}
        if "preset" in raw:
            preset = kind.presets[self.choice(raw["preset"], "controller.params.preset",
                                              tuple(kind.presets))]
        params = []
        for name, param in kind.params.items():
            key_path = f"controller.params.{name}"
            value = self.number(raw.get(name, preset.get(name, param.default)), key_path)
            if value < param.minimum or (param.strict and value == param.minimum):
                relation = ">" if param.strict else ">="
                raise self.fail(key_path, f"must be {relation} {param.minimum:g}, got {value:g}")
            if not value < param.below:
                raise self.fail(key_path, f"must be < {param.below:g}, got {value:g}")
            params.append((name, value))
        return ControllerSpec(kind=kind_name, engine=engine, params=tuple(params))

    def physics(self, raw: Any, dt: float) -> Physics:
        section = self.mapping(raw, "physics", {"timestep", "front_wheels", "friction",
                                                "barrier_guard", "faults", "boid_coupling"},
                               set())
        default = dt / math.ceil(dt / DEFAULT_TIMESTEP - 1e-9)
        timestep = self.number(section.get("timestep", default), "physics.timestep",
                               positive=True)
        if timestep > dt:
            raise self.fail("physics.timestep", f"must not exceed time.dt ({dt:g})")
        substeps = dt / timestep
        if abs(substeps - round(substeps)) > 1e-9 * substeps:
            raise self.fail("physics.timestep", f"must divide time.dt ({dt:g}) a whole number "
                            f"of times, got {timestep:g} ({substeps:.4g} steps per control "
                            f"period); for example {dt / math.ceil(substeps):g}")
        if dt / timestep > MAX_SUBSTEPS:
            raise self.fail("physics.timestep", f"{dt / timestep:.3g} physics steps per control "
                            f"step (time.dt/physics.timestep) exceeds the limit of "
                            f"{MAX_SUBSTEPS}; raise the timestep")
        front = self.choice(section.get("front_wheels", "caster"), "physics.front_wheels",
                            FRONT_WHEELS)
        friction = self.number(section.get("friction", 1.0), "physics.friction", positive=True)
        guard = self.number(section.get("barrier_guard", 0.0), "physics.barrier_guard",
                            nonnegative=True)
        if guard >= 0.5:
            raise self.fail("physics.barrier_guard", f"must be < 0.5 (a fraction of v_max and "
                            f"w_max), got {guard:g}")
        faults = self.faults(section.get("faults", {}), timestep)
        coupling = self.choice(section.get("boid_coupling", "period"), "physics.boid_coupling",
                               BOID_COUPLINGS)
        return Physics(timestep=timestep, front_wheels=front, friction=friction,
                       barrier_guard=guard, faults=faults, boid_coupling=coupling)

    def faults(self, raw: Any, timestep: float) -> Faults:
        """`physics.faults` (scenario/faults.py): every value checked, the delay a whole number of
        physics timesteps."""
        where = "physics.faults"
        section = self.mapping(raw, where, _FAULT_KEYS, set())
        noise_raw = self.mapping(section.get("sensor_noise", {}), f"{where}.sensor_noise",
                                 set(SENSOR_CHANNELS), set())
        noise = SensorNoise(**{name: self.number(noise_raw.get(name, 0.0),
                                                 f"{where}.sensor_noise.{name}",
                                                 nonnegative=True)
                               for name in SENSOR_CHANNELS})
        delay = self.number(section.get("actuation_delay", 0.0), f"{where}.actuation_delay",
                            nonnegative=True)
        slots = delay / timestep
        if abs(slots - round(slots)) > 1e-6 * max(1.0, slots):
            raise self.fail(f"{where}.actuation_delay", f"must be a multiple of "
                            f"physics.timestep ({timestep:g} s), got {delay:g}")
        errors = {}
        for name in ("mass_error", "inertia_error"):
            value = self.number(section.get(name, 0.0), f"{where}.{name}")
            if value <= -1:
                raise self.fail(f"{where}.{name}", f"must be > -1 (a relative error), got "
                                f"{value:g}")
            errors[name] = value
        friction = section.get("friction")
        return Faults(
            sensor_noise=noise, actuation_delay=delay,
            actuation_noise=self.number(section.get("actuation_noise", 0.0),
                                        f"{where}.actuation_noise", nonnegative=True),
            friction=None if friction is None else self.number(friction, f"{where}.friction",
                                                               positive=True),
            boid_speed_factor=self.number(section.get("boid_speed_factor", 1.0),
                                          f"{where}.boid_speed_factor", positive=True),
            seed=self.integer(section.get("seed", 0), f"{where}.seed", minimum=0,
                              maximum=2 ** 63 - 1),
            **errors)

    def check_ackermann(self, physics: dict, cars: Cars) -> None:
        """`mapping: ackermann` steers the front wheels (docs/model.md): `front_wheels` must be
        steered or absent, and each car's minimum turning radius P / tan(phi_max) must exceed
        half its width, or the inner wheel's Ackermann angle would pass 90 degrees."""
        if isinstance(physics, dict) and physics.get("front_wheels", "steered") != "steered":
            raise self.fail("physics.front_wheels", "mapping ackermann steers the front wheels: "
                            "use steered or leave the key out")
        rho_min = cars.wheelbase / np.tan(cars.phi_max)
        tight = np.flatnonzero(rho_min <= cars.width / 2)
        if len(tight):
            k = int(tight[0])
            raise self.fail(f"cars[{k}].phi_max", f"mapping ackermann needs the minimum turning "
                            f"radius P / tan(phi_max) = {rho_min[k]:.3g} to exceed half the "
                            f"width ({cars.width[k] / 2:g})")

    def cars(self, raw: Any, width: float, height: float) -> Cars:
        if not isinstance(raw, list) or not raw:
            raise self.fail("cars", f"expected a non-empty list of cars, got {_kind(raw)}")
        if len(raw) > MAX_CARS:
            raise self.fail("cars", f"{len(raw)} cars exceeds the limit of {MAX_CARS}")
        rows = [self.car(item, f"cars[{k}]", width, height) for k, item in enumerate(raw)]
        names = [row["name"] for row in rows]
        for k, car_name in enumerate(names):
            if names.index(car_name) != k:
                raise self.fail(f"cars[{k}].name", f"duplicate car name {car_name!r}")
        arrays = {key: _readonly(np.array([row[key] for row in rows], dtype=float))
                  for key in rows[0] if key != "name"}
        return Cars(names=tuple(names), **arrays)

    def car(self, raw: Any, key_path: str, width: float, height: float) -> dict:
        car = self.mapping(raw, key_path, _CAR_KEYS, {"start", "target"})
        values = {**_CAR_DEFAULTS, **car}
        row: dict[str, Any] = {}
        row["name"] = self.name(car.get("name", key_path.replace("[", "").replace("]", "")),
                                f"{key_path}.name")
        for key in ("length", "width", "v_max", "mass", "target_tolerance", "heading_tolerance"):
            row[key] = self.number(values[key], f"{key_path}.{key}", positive=True)
        row["clearance"] = self.vector(values["clearance"], f"{key_path}.clearance", 2,
                                       nonnegative=True)
        row["wheelbase"] = self.number(values.get("wheelbase", row["length"]),
                                       f"{key_path}.wheelbase", positive=True)
        if row["wheelbase"] > row["length"]:
            raise self.fail(f"{key_path}.wheelbase",
                            f"must not exceed length ({row['length']:g})")
        phi_max = self.number(values["phi_max"], f"{key_path}.phi_max")
        if not 0 < phi_max < math.pi / 2:
            raise self.fail(f"{key_path}.phi_max", f"must be in (0, pi/2), got {phi_max:g}")
        row["phi_max"] = phi_max
        gains = self.mapping(car.get("gains", {}), f"{key_path}.gains", _CAR_GAINS, set())
        gains = {**_CAR_GAIN_DEFAULTS, **gains}
        row["tau"] = self.gain(gains["tau"], f"{key_path}.gains.tau", 4)
        row["varphi"] = self.gain(gains["varphi"], f"{key_path}.gains.varphi", 1)[0]
        row["xi"] = self.gain(gains["xi"], f"{key_path}.gains.xi", 2)
        row["delta"] = self.gain(gains["delta"], f"{key_path}.gains.delta", 2, positive=True)
        eps1, eps2 = row["clearance"]
        row["radius"] = math.hypot(2 * eps1 + row["length"], 2 * eps2 + row["width"]) / 2
        row["w_max"] = row["v_max"] * math.tan(phi_max) / row["wheelbase"]
        for key in ("start", "target"):
            pose = self.vector(car[key], f"{key_path}.{key}", 3)
            self.check_inside(pose[:2], row["radius"], width, height, f"{key_path}.{key}")
            row[key] = pose
        return row

    def swarms(self, raw: Any, width: float, height: float) -> Boids:
        if not isinstance(raw, list):
            raise self.fail("swarms", f"expected a list of swarms, got {_kind(raw)}")
        names: list[str] = []
        parts: list[dict[str, np.ndarray]] = []
        for s, item in enumerate(raw):
            part = self.swarm(item, f"swarms[{s}]", width, height)
            swarm_name = part.pop("name")
            if swarm_name in names:
                raise self.fail(f"swarms[{s}].name", f"duplicate swarm name {swarm_name!r}")
            names.append(swarm_name)
            part["swarm_index"] = np.full(len(part["start"]), s, dtype=int)
            parts.append(part)
        total = sum(len(part["start"]) for part in parts)
        if total > MAX_BOIDS:
            raise self.fail("swarms", f"{total} boids exceeds the limit of {MAX_BOIDS}")
        keys = ("swarm_index", "start", "radius", "gamma", "eta", "beta", "sigma", "alpha")
        shapes = {"start": (0, 2), "eta": (0, 4), "alpha": (0, 2)}
        arrays = {}
        for key in keys:
            if parts:
                arrays[key] = np.concatenate([part[key] for part in parts])
            else:
                arrays[key] = np.zeros(shapes.get(key, (0,)), dtype=int if key == "swarm_index"
                                       else float)
        return Boids(swarm_names=tuple(names), **{k: _readonly(v) for k, v in arrays.items()})

    def swarm(self, raw: Any, key_path: str, width: float, height: float) -> dict:
        swarm = self.mapping(raw, key_path, _SWARM_KEYS, {"radius"})
        swarm_name = self.name(swarm.get("name", f"swarm{key_path[7:-1]}"), f"{key_path}.name")
        radius = self.number(swarm["radius"], f"{key_path}.radius", positive=True)
        generated = {"count", "center", "spread", "seed"}
        if "positions" in swarm:
            clash = sorted(generated & set(swarm))
            if clash:
                raise self.fail(f"{key_path}.{clash[0]}", "give either positions or "
                                "count/center/spread/seed, not both")
            positions_raw = swarm["positions"]
            if not isinstance(positions_raw, list) or not positions_raw:
                raise self.fail(f"{key_path}.positions",
                                f"expected a non-empty list of [x, y], got {_kind(positions_raw)}")
            if len(positions_raw) > MAX_BOIDS:
                raise self.fail(f"{key_path}.positions",
                                f"{len(positions_raw)} boids exceeds the limit of {MAX_BOIDS}")
            positions = np.array([self.vector(p, f"{key_path}.positions[{i}]", 2)
                                  for i, p in enumerate(positions_raw)])
        else:
            missing = sorted(generated - set(swarm))
            if missing:
                raise self.fail(f"{key_path}.{missing[0]}",
                                "missing required key (or give positions)")
            count = self.integer(swarm["count"], f"{key_path}.count", minimum=1,
                                 maximum=MAX_BOIDS)
            center = self.vector(swarm["center"], f"{key_path}.center", 2)
            spread = self.number(swarm["spread"], f"{key_path}.spread", positive=True)
            seed = self.integer(swarm["seed"], f"{key_path}.seed", minimum=0, maximum=2**63 - 1)
            positions = generate_swarm(count, center, spread, radius, seed, width, height,
                                       self.fail, key_path)
        for i, position in enumerate(positions):
            self.check_inside(position, radius, width, height, f"{key_path}.positions[{i}]")
        n = len(positions)
        gains = self.mapping(swarm.get("gains", {}), f"{key_path}.gains", _SWARM_GAINS, set())
        gains = {**_SWARM_GAIN_DEFAULTS, **gains}
        row = {
            "gamma": self.gain(gains["gamma"], f"{key_path}.gains.gamma", 1)[0],
            "eta": self.gain(gains["eta"], f"{key_path}.gains.eta", 4),
            "beta": self.gain(gains["beta"], f"{key_path}.gains.beta", 1)[0],
            "sigma": self.gain(gains["sigma"], f"{key_path}.gains.sigma", 1)[0],
            "alpha": self.gain(gains["alpha"], f"{key_path}.gains.alpha", 2, positive=True),
        }
        return {
            "name": swarm_name,
            "start": positions.astype(float),
            "radius": np.full(n, radius),
            "gamma": np.full(n, row["gamma"]),
            "eta": np.tile(row["eta"], (n, 1)),
            "beta": np.full(n, row["beta"]),
            "sigma": np.full(n, row["sigma"]),
            "alpha": np.tile(row["alpha"], (n, 1)),
        }

    # -- geometric checks ------------------------------------------------------------------------

    def check_inside(self, position: Any, radius: float, width: float, height: float,
                     key_path: str) -> None:
        """The disk must lie strictly inside the walls: WV > 0 (docs/math.md, the domain of L)."""
        x, y = float(position[0]), float(position[1])
        margins = {"left wall": x - radius, "bottom wall": y - radius,
                   "right wall": width - x - radius, "top wall": height - y - radius}
        for wall, margin in margins.items():
            if margin <= 0:
                outside = x < 0 or x > width or y < 0 or y > height
                where = "outside the workspace" if outside else f"inside the {wall} margin"
                raise self.fail(key_path, f"({x:g}, {y:g}) with radius {radius:.3g} is {where}")

    def check_start_overlaps(self, cars: Cars, boids: Boids) -> None:
        """Start disks may not overlap: M, Q, S > 0 at t = 0 (docs/math.md, the domain of L)."""
        car_xy, boid_xy = cars.start[:, :2], boids.start
        overlap = _first_overlap(car_xy, cars.radius, car_xy, cars.radius, same=True)
        if overlap is not None:
            k, l = overlap
            raise self.fail(f"cars[{l}].start", f"overlaps the start of cars[{k}] "
                            f"({cars.names[k]!r})")
        overlap = _first_overlap(boid_xy, boids.radius, car_xy, cars.radius, same=False)
        if overlap is not None:
            i, k = overlap
            raise self.fail(self.boid_key(boids, i), f"boid overlaps the start of cars[{k}] "
                            f"({cars.names[k]!r})")
        overlap = _first_overlap(boid_xy, boids.radius, boid_xy, boids.radius, same=True)
        if overlap is not None:
            i, j = overlap
            raise self.fail(self.boid_key(boids, j), f"boid overlaps {self.boid_key(boids, i)}")

    @staticmethod
    def boid_key(boids: Boids, i: int) -> str:
        s = int(boids.swarm_index[i])
        first = int(np.argmax(boids.swarm_index == s))
        return f"swarms[{s}].positions[{i - first}]"


def generate_swarm(count: int, center: list[float], spread: float, radius: float, seed: int,
                   width: float, height: float, fail: Any = None, key_path: str = "") -> np.ndarray:
    """Deterministic, non-overlapping boid positions: Gaussian about `center` with std `spread`.

    Candidates come from `numpy.random.default_rng(seed)` and are accepted in order when their
    disk is inside the walls and clear of every accepted disk by at least one radius (a closer
    start makes beta/Q^2 huge and the first steps stiff), so the result depends only on the
    arguments. Raises ScenarioError if the area is too crowded.
    """
    rng = np.random.default_rng(seed)
    accepted = np.empty((count, 2))
    filled = 0
    min_gap = 3.0 * radius
    min_gap_sq = min_gap ** 2
    attempts = 0
    max_attempts = 200 * count + 1000
    # Accepted disks by grid cell, so a candidate is tested against its neighbours only; a
    # cell is wider than the gap (with margin for rounding), so every disk closer than the gap
    # lies in the 3 x 3 cells around the candidate's. Same test, same order: same result as
    # testing against every accepted disk.
    cell = 1.5 * min_gap
    use_grid = (min_gap_sq > 0 and math.isfinite(cell) and math.isfinite(width / cell)
                and math.isfinite(height / cell))
    grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
    with np.errstate(all="ignore"):
        while filled < count and attempts < max_attempts:
            batch = rng.normal(loc=center, scale=spread, size=(max(64, 2 * (count - filled)), 2))
            attempts += len(batch)
            inside = ((radius < batch[:, 0]) & (batch[:, 0] < width - radius)
                      & (radius < batch[:, 1]) & (batch[:, 1] < height - radius))
            batch = batch[inside]
            if filled and len(batch) and len(batch) * filled <= 1_000_000:
                # Candidates too close to a disk accepted before this batch stay rejected.
                gap_sq = np.sum((accepted[None, :filled] - batch[:, None]) ** 2, axis=2)
                batch = batch[~np.any(gap_sq < min_gap_sq, axis=1)]
            for x, y in batch.tolist():
                if use_grid:
                    cx, cy = math.floor(x / cell), math.floor(y / cell)
                    if any((x - ax) * (x - ax) + (y - ay) * (y - ay) < min_gap_sq
                           for i in (cx - 1, cx, cx + 1) for j in (cy - 1, cy, cy + 1)
                           for ax, ay in grid.get((i, j), ())):
                        continue
                    grid.setdefault((cx, cy), []).append((x, y))
                elif filled and np.min(np.sum((accepted[:filled] - (x, y)) ** 2,
                                              axis=1)) < min_gap_sq:
                    continue
                accepted[filled] = (x, y)
                filled += 1
                if filled == count:
                    break
    if filled < count:
        message = (f"cannot place {count} boids of radius {radius:g} within spread {spread:g} "
                   f"of {center} (placed {filled}); increase spread or reduce count")
        if fail is None:
            raise ValueError(message)
        raise fail(f"{key_path}.count", message)
    return accepted


def _first_overlap(a_xy: np.ndarray, a_r: np.ndarray, b_xy: np.ndarray, b_r: np.ndarray,
                   same: bool) -> tuple[int, int] | None:
    """First (i, j) with disks a_i and b_j overlapping (j > i when `same`), or None.

    Only pairs whose x distance is within reach are tested (sweep on x sorted b), so 20000
    spread-out boids take milliseconds, not the minute an all-pairs test takes; the test of a
    pair and the order of the answer are those of the all-pairs test."""
    if len(a_xy) == 0 or len(b_xy) == 0:
        return None
    order = np.argsort(b_xy[:, 0], kind="stable")
    b_x = b_xy[order, 0]
    reach = (a_r + b_r.max()) * (1 + 1e-9) + 1e-300
    lo = np.searchsorted(b_x, a_xy[:, 0] - reach, side="left")
    hi = np.searchsorted(b_x, a_xy[:, 0] + reach, side="right")
    counts = np.maximum(hi - lo, 0)
    if counts.sum() > 20_000_000:  # crowded in x: all pairs, in blocks
        return _first_overlap_all_pairs(a_xy, a_r, b_xy, b_r, same)
    i = np.repeat(np.arange(len(a_xy)), counts)
    offsets = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts)
    j = order[np.repeat(lo, counts) + offsets]
    if same:
        keep = j > i
        i, j = i[keep], j[keep]
    delta = a_xy[i] - b_xy[j]
    gap = np.sqrt(delta[:, 0] * delta[:, 0] + delta[:, 1] * delta[:, 1]) - (a_r[i] + b_r[j])
    hits = gap <= 0
    if not np.any(hits):
        return None
    i, j = i[hits], j[hits]
    first = np.lexsort((j, i))[0]
    return int(i[first]), int(j[first])


def _first_overlap_all_pairs(a_xy: np.ndarray, a_r: np.ndarray, b_xy: np.ndarray,
                             b_r: np.ndarray, same: bool) -> tuple[int, int] | None:
    chunk = 512
    for start in range(0, len(a_xy), chunk):
        block = a_xy[start:start + chunk]
        gap = (np.linalg.norm(block[:, None, :] - b_xy[None, :, :], axis=2)
               - (a_r[start:start + chunk, None] + b_r[None, :]))
        if same:
            rows = np.arange(start, start + len(block))
            gap[rows[:, None] >= np.arange(len(b_xy))[None, :]] = np.inf
        hits = np.argwhere(gap <= 0)
        if len(hits):
            i, j = hits[0]
            return int(i + start), int(j)
    return None


def _name_ok(value: str) -> bool:
    return 0 < len(value) <= 64 and set(value) <= _NAME_OK and not value.startswith(".")


def _short_repr(value: Any, limit: int = 40) -> str:
    text = repr(value) if isinstance(value, (str, int, float, bool, type(None))) else _kind(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _key_text(key: str) -> str:
    """A mapping key as it goes into a key path: bare if plain, else quoted and shortened."""
    return key if key and len(key) <= 64 and set(key) <= _NAME_OK else _short_repr(key)


def _exponent_hint(value: Any) -> str:
    """For text YAML 1.1 left unread that is a number in exponent form without a dot or a
    signed exponent (1e9, 2E-3: PyYAML loads them as strings), how to write it."""
    if not isinstance(value, str) or "e" not in value.lower():
        return ""
    try:
        number = float(value)
    except ValueError:
        return ""
    if not math.isfinite(number):
        return ""
    return f" (YAML reads {value.strip()} as text: write it as {number:.6e})"


def _kind(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"a boolean ({value})"
    if isinstance(value, int) and abs(value) >= 2 ** 64:  # repr() refuses > 4300 digits
        return f"an integer of {value.bit_length()} bits"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    return type(value).__name__
