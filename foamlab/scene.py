"""Scenes and presets: the versioned JSON format, its validation and load/save.

A preset is a JSON object with the top-level keys ``version``, ``name``, ``description``, ``frame_rate``,
``duration``, ``foam``, ``objects``, ``periodic``, ``accuracy`` and ``render``. The schema is written once, as msgspec structs below; every
error becomes a :class:`foamlab.PresetError` whose message starts with the field path
(``foam.k_air``, ``objects[1].radius``) and says what is allowed. Formulas and conventions:
``docs/model.md``.
"""

from __future__ import annotations

import json
import math
import os
import re
from typing import Annotated, Any, Literal, Optional, Union

import msgspec
import numpy as np
from msgspec import Meta, Struct

from .errors import PresetError
from .state import FoamState, atomic_write_bytes

PRESET_VERSION = 1

Vec3 = tuple[float, float, float]
Positive = Annotated[float, Meta(gt=0)]
NonNegative = Annotated[float, Meta(ge=0)]
Unit = Annotated[float, Meta(ge=0, le=1)]
Appearance = Literal["opaque", "glass", "liquid", "hidden"]


class _Strict(Struct, forbid_unknown_fields=True, omit_defaults=False):
    pass


# ----------------------------------------------------------------------------------------- foam

class Initial(_Strict):
    """Initial bubbles: explicit ``positions`` + ``radii``, or a random packing (``count``, ``box``...)."""

    positions: Optional[list[Vec3]] = None
    radii: Optional[list[Positive]] = None
    count: Optional[Annotated[int, Meta(ge=0, le=5_000_000)]] = None
    box: Optional[tuple[Vec3, Vec3]] = None
    radius_mean: Optional[Positive] = None
    radius_std: NonNegative = 0.0
    seed: Annotated[int, Meta(ge=0)] = 0


class Source(_Strict):
    """New bubbles (§4.5): a Poisson process of ``rate`` per second, uniform in ``box``."""

    rate: NonNegative
    box: tuple[Vec3, Vec3]
    radius_mean: Positive
    radius_std: NonNegative = 0.0
    radius_min: Optional[Positive] = None
    radius_max: Optional[Positive] = None


class Foam(_Strict):
    """The §4 coefficients and the bubbles. ``k_air`` must be positive (docs/model.md)."""

    k_r: Positive = 1.0
    k_a: NonNegative = 0.0
    k_v: NonNegative = 1.0
    k_air: Positive = 0.1
    gravity: Vec3 = (0.0, 0.0, 0.0)
    rupture_rate: NonNegative = 0.0
    initial: Initial = msgspec.field(default_factory=Initial)
    sources: list[Source] = msgspec.field(default_factory=list)


# -------------------------------------------------------------------------------------- objects

class _Object(_Strict, tag_field="kind"):
    velocity: Vec3 = (0.0, 0.0, 0.0)
    k_of: NonNegative = 1.0
    k_r: Optional[Positive] = None
    k_a: Optional[NonNegative] = None
    appearance: Optional[Appearance] = None
    color: Optional[tuple[Unit, Unit, Unit]] = None
    ior: Optional[Annotated[float, Meta(ge=1, le=3)]] = None
    distance: Optional[Positive] = None
    simulate: bool = True

    is_container = False

    def surface_appearance(self) -> str:
        return self.appearance or ("glass" if self.is_container else "opaque")

    def surface_color(self) -> tuple[float, float, float]:
        return self.color or (0.8, 0.8, 0.8)

    def surface_ior(self) -> Optional[float]:
        """The object's index of refraction: ``ior``, else 1.33 for a liquid, else None (glass: the
        render section's ``glass_ior``, 1.5 by default)."""
        if self.ior is not None:
            return float(self.ior)
        return 1.33 if self.surface_appearance() == "liquid" else None

    def absorption(self) -> tuple[float, float, float]:
        """A liquid's absorption coefficient per scene unit (Beer-Lambert): ``-ln(color) /
        distance`` per channel (``distance`` 1 by default); 0 for every other appearance. A
        channel of colour 0 absorbs everything (a large finite coefficient)."""
        if self.surface_appearance() != "liquid":
            return (0.0, 0.0, 0.0)
        d = float(self.distance) if self.distance is not None else 1.0
        return tuple(-math.log(max(float(c), 1e-30)) / d for c in self.surface_color())


class Plane(_Object, tag="plane"):
    """A plane through ``point``; bubbles stay on the side ``normal`` points to."""

    point: Vec3 = (0.0, 0.0, 0.0)
    normal: Vec3 = (0.0, 0.0, 1.0)

    def halfspaces(self) -> np.ndarray:
        m = _unit(self.normal)
        return np.array([[*m, float(np.dot(m, self.point))]])


class Sphere(_Object, tag="sphere"):
    """A sphere obstacle; bubbles stay outside."""

    center: Vec3 = (0.0, 0.0, 0.0)
    radius: Positive = 1.0


class Box(_Object, tag="box"):
    """An axis-aligned box container (``min``, ``max`` corners); bubbles stay inside."""

    min: Vec3 = (0.0, 0.0, 0.0)
    max: Vec3 = (1.0, 1.0, 1.0)
    is_container = True

    def halfspaces(self) -> np.ndarray:
        lo, hi = self.min, self.max
        rows = []
        for a in range(3):
            e = [0.0, 0.0, 0.0]
            e[a] = 1.0
            rows.append([*e, lo[a]])
            e = [0.0, 0.0, 0.0]
            e[a] = -1.0
            rows.append([*e, -hi[a]])
        return np.array(rows)


class Prism(_Object, tag="prism"):
    """A closed n-sided glass: bottom centre ``center``, circumradius ``radius``, axis +z."""

    center: Vec3 = (0.0, 0.0, 0.0)
    radius: Positive = 1.0
    height: Positive = 1.0
    sides: Annotated[int, Meta(ge=3, le=256)] = 12
    is_container = True

    def halfspaces(self) -> np.ndarray:
        cx, cy, cz = self.center
        apothem = self.radius * math.cos(math.pi / self.sides)
        rows = [[0.0, 0.0, 1.0, cz], [0.0, 0.0, -1.0, -(cz + self.height)]]
        for k in range(self.sides):
            phi = (2 * k + 1) * math.pi / self.sides  # face between vertex k and k + 1
            m = (-math.cos(phi), -math.sin(phi), 0.0)
            rows.append([*m, m[0] * cx + m[1] * cy - apothem])
        return np.array(rows)


class Convex(_Object, tag="convex"):
    """A convex container: rows ``[mx, my, mz, o]`` meaning ``m . p >= o`` inside (normalised)."""

    planes: list[tuple[float, float, float, float]] = msgspec.field(default_factory=list)
    is_container = True

    def halfspaces(self) -> np.ndarray:
        h = np.array(self.planes, dtype=float).reshape(-1, 4)
        return h / np.linalg.norm(h[:, :3], axis=1)[:, None]


SceneObject = Union[Plane, Sphere, Box, Prism, Convex]
OBJECT_KINDS = ("plane", "sphere", "box", "prism", "convex")


# ------------------------------------------------------------------------------------- periodic

class Periodic(_Strict):
    """Periodic boundaries (docs/model.md "Periodic boxes", foamlab/geometry/periodic.py): the box
    ``[[x0, y0, z0], [x1, y1, z1]]``, which ``axes`` repeat, and Lees-Edwards ``shear_rate`` (the x
    velocity gained per unit of y; needs x and y periodic)."""

    box: tuple[Vec3, Vec3]
    axes: tuple[bool, bool, bool] = (True, True, True)
    shear_rate: float = 0.0
    # the Lees-Edwards strain at t = 0: the images one box up in y start slid by strain L_y in x
    # (a static shear when shear_rate is 0, as for a shear modulus)
    strain: float = 0.0


# ------------------------------------------------------------------------------------- accuracy

class AccuracySettings(_Strict):
    """Manual accuracy: start from ``level`` and override any field (see foamlab/sim/accuracy.py)."""

    level: Literal["draft", "balanced", "accurate"] = "balanced"
    integrator: Optional[Literal["euler", "heun", "ralston", "ab2", "rk23", "rk45"]] = None
    dt: Optional[Positive] = None
    tol: Optional[Positive] = None
    solver: Optional[Literal["jacobi", "cg", "chebyshev"]] = None
    solver_tol: Optional[Positive] = None
    jacobi_sweeps: Optional[Annotated[int, Meta(ge=1, le=1000)]] = None
    cg_max_iter: Optional[Annotated[int, Meta(ge=1, le=100000)]] = None
    skin: Optional[NonNegative] = None
    max_move: Optional[Annotated[float, Meta(gt=0, le=1)]] = None
    cfl: Optional[NonNegative] = None
    subcycle: Optional[bool] = None


Accuracy = Union[Literal["draft", "balanced", "accurate"], AccuracySettings]


# ---------------------------------------------------------------------------------------- scene

class Scene(_Strict):
    """A whole scene: foam, objects, accuracy and render settings. Build with :meth:`load` or
    :meth:`from_dict`; both validate everything and raise :class:`PresetError`."""

    version: int = PRESET_VERSION
    name: str = "untitled"
    # what the scene shows and the figures that matter for it, in plain words (the lab shows it)
    description: str = ""
    frame_rate: Annotated[float, Meta(gt=0, le=1000)] = 25.0
    # the clip's length in simulated seconds: the lab starts the scene over when it is reached
    # (its Loop toggle); None: it runs on
    duration: Optional[Annotated[float, Meta(gt=0, le=1e6)]] = None
    foam: Foam = msgspec.field(default_factory=Foam)
    objects: list[SceneObject] = msgspec.field(default_factory=list)
    periodic: Optional[Periodic] = None
    accuracy: Accuracy = "balanced"
    render: dict[str, Any] = msgspec.field(default_factory=dict)

    # -- construction
    @classmethod
    def from_dict(cls, d: Any) -> "Scene":
        if not isinstance(d, dict):
            raise PresetError("", f"a preset must be a JSON object, got {type(d).__name__}")
        try:
            scene = msgspec.convert(_plain(d), type=cls, strict=True)
        except msgspec.ValidationError as e:
            raise _translate(e, cls) from None
        scene._check()
        return scene

    @classmethod
    def load(cls, path) -> "Scene":
        try:
            with open(path, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise PresetError("", f"cannot read preset {path}: {e.strerror or e}") from None
        try:
            d = json.loads(raw)
        except (ValueError, UnicodeDecodeError) as e:
            raise PresetError("", f"{path} is not valid JSON: {e}") from None
        return cls.from_dict(_paths_from(d, os.path.dirname(os.path.abspath(path))))

    @classmethod
    def from_json(cls, text: str) -> "Scene":
        try:
            d = json.loads(text)
        except ValueError as e:
            raise PresetError("", f"not valid JSON: {e}") from None
        return cls.from_dict(d)

    def to_dict(self) -> dict:
        """Plain JSON data (lists, dicts, numbers): exactly what :meth:`save` writes."""
        return msgspec.json.decode(msgspec.json.encode(self))

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2)

    def save(self, path) -> None:
        """Write the preset atomically (temporary file in the same folder, then rename)."""
        atomic_write_bytes(path, (self.to_json() + "\n").encode())

    def replace(self, **changes) -> "Scene":
        return msgspec.structs.replace(self, **changes)

    # -- derived data
    def initial_state(self) -> FoamState:
        return make_initial_state(self.foam.initial)

    def gravity_number(self, state: FoamState | None = None):
        """The foam's gravity number (its weight against the cohesion the model measures for its
        ``k_a / k_r``; foamlab/rheology.py, docs/model.md "Gravity number") for ``state`` or the
        initial bubbles: a :class:`foamlab.rheology.GravityNumber` with the verdict in ``hint``."""
        from .rheology import gravity_number

        st = self.initial_state() if state is None else state
        return gravity_number(self.foam, st.positions, st.radii)

    def simulated_objects(self) -> list:
        """The objects the simulation and the geometry see: all but the render-only ones
        (``simulate: false``)."""
        return [o for o in self.objects if o.simulate]

    # -- validation beyond types
    def _check(self) -> None:
        if self.version != PRESET_VERSION:
            raise PresetError("version", f"unsupported preset version {self.version}; "
                              f"this foamlab reads version {PRESET_VERSION}")
        _check_finite(msgspec.to_builtins(self), "")
        _check_initial(self.foam.initial, "foam.initial")
        for i, s in enumerate(self.foam.sources):
            p = f"foam.sources[{i}]"
            _check_box(s.box, p + ".box")
            lo = s.radius_min if s.radius_min is not None else 0.0
            if s.radius_max is not None and s.radius_max < lo:
                raise PresetError(p + ".radius_max", "must be >= radius_min")
        for i, o in enumerate(self.objects):
            _check_object(o, f"objects[{i}]")
        if self.periodic is not None:
            _check_periodic(self.periodic, self.objects)
        if self.render:
            from . import render_schema

            render_schema.validate_render(self.render, "render")
            if isinstance(self.render.get("periodic_view"), dict):
                from .geometry.tile import view_tiles  # tiles only on the axes that repeat

                view_tiles(self, self.render["periodic_view"])


# --------------------------------------------------------------------------------- validation

def _paths_from(d, folder: str):
    """The preset ``d`` with a relative environment-map ``path`` taken from the preset's ``folder``
    (made absolute), as a user who keeps a map beside the preset expects."""
    env = d.get("render", {}).get("environment") if isinstance(d, dict) and isinstance(
        d.get("render"), dict) else None
    if isinstance(env, dict) and env.get("kind") == "map" and isinstance(env.get("path"), str):
        p = os.path.expanduser(env["path"])
        if p.strip() and not os.path.isabs(p):
            d = {**d, "render": {**d["render"], "environment": {**env, "path": os.path.join(folder, p)}}}
    return d


def _plain(x):
    """numpy arrays and scalars -> lists and Python numbers (the API accepts both)."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    return x


_FIELD_PATH = re.compile(r"^(.*) - at `\$(.*)`$", re.S)


def _translate(e: msgspec.ValidationError, cls) -> PresetError:
    """Turn msgspec's ``"Expected ... - at `$.foam.k_r`"`` into ``PresetError("foam.k_r", ...)``."""
    msg = str(e)
    m = _FIELD_PATH.match(msg)
    what, path = (m.group(1), m.group(2).lstrip(".")) if m else (msg, "")
    u = re.match(r"Object contains unknown field `(.*)`", what)
    if u:
        allowed = _allowed_fields(path)
        path = f"{path}.{u.group(1)}" if path else u.group(1)
        what = "unknown field" + (f"; allowed: {', '.join(allowed)}" if allowed else "")
    elif "Object missing required field" in what:
        f = re.search(r"`(.*)`", what).group(1)
        path = f"{path}.{f}" if path else f
        what = "required field is missing"
    elif what.startswith("Invalid value") and path.endswith("kind"):
        what = f"{what}; allowed kinds: {', '.join(OBJECT_KINDS)}"
    elif what.startswith("Invalid enum value"):
        choices = _CHOICES.get(re.sub(r"\[\d+\]", "", path).split(".")[-1])
        if choices:
            what = f"{what}; allowed: {', '.join(choices)}"
    return PresetError(path, _plain_words(what))


_KINDS = {"float": "a number", "int": "a whole number", "str": "a string", "array": "a list",
          "object": "an object", "bool": "true or false", "null": "null"}


def _plain_words(what: str) -> str:
    """msgspec's ``Expected `float` > 0.0`` -> ``must be a number > 0.0``, and the like."""
    m = re.fullmatch(r"Expected `(\w+)` ([<>]=?) (\S+)", what)
    if m:
        return f"must be {_KINDS.get(m.group(1), m.group(1))} {m.group(2)} {m.group(3)}"
    m = re.fullmatch(r"Expected `(\w+)`, got `(\w+)`", what)
    if m:
        return f"must be {_KINDS.get(m.group(1), m.group(1))}, got {_KINDS.get(m.group(2), m.group(2))}"
    m = re.fullmatch(r"Expected `array` of length (\d+), got (\d+)", what)
    if m:
        return f"must be a list of {m.group(1)} numbers, got {m.group(2)}"
    m = re.fullmatch(r"Expected `array` of length (>=|<=) (\d+)", what)
    if m:
        return f"must be a list of {m.group(1)} {m.group(2)} items"
    return what.replace("`", "'")


_CHOICES = {
    "appearance": ("opaque", "glass", "liquid", "hidden"),
    "accuracy": ("draft", "balanced", "accurate", "or an object of settings"),
    "level": ("draft", "balanced", "accurate"),
    "integrator": ("euler", "heun", "ralston", "ab2", "rk23", "rk45"),
    "solver": ("jacobi", "cg", "chebyshev"),
}


def _allowed_fields(path: str) -> list[str]:
    """The field names allowed at a path like ``foam.sources[0]`` (for 'unknown field' messages)."""
    parts = re.sub(r"\[\d+\]", "", path).split(".") if path else []
    t: Any = Scene
    for p in parts:
        if t is Scene and p == "objects":
            return []
        ann = {f.name: f.type for f in msgspec.structs.fields(t)}
        t = ann.get(p)
        while hasattr(t, "__args__") and not (isinstance(t, type) and issubclass(t, Struct)):
            t = next((a for a in t.__args__ if isinstance(a, type) and issubclass(a, Struct)), None)
        if t is None:
            return []
    return [f.name for f in msgspec.structs.fields(t)] if isinstance(t, type) else []


def _check_finite(x, path):
    if isinstance(x, float) and not math.isfinite(x):
        raise PresetError(path, f"must be a finite number, got {x}")
    if isinstance(x, dict):
        for k, v in x.items():
            if k != "render":
                _check_finite(v, f"{path}.{k}" if path else k)
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            _check_finite(v, f"{path}[{i}]")


def _check_box(box, path):
    lo, hi = box
    for a in range(3):
        if not lo[a] < hi[a]:
            raise PresetError(path, f"the first corner must be below the second on every axis, "
                              f"got {list(lo)} and {list(hi)}")


def _check_periodic(per: Periodic, objects):
    """A box with positive sides, at least one periodic axis, shear only with x and y periodic,
    and objects only where the box does not repeat: a plane whose normal is perpendicular to every
    periodic axis (a wall the images share); any other object would need images of its own."""
    _check_box(per.box, "periodic.box")
    if not any(per.axes):
        raise PresetError("periodic.axes", "at least one axis must be periodic, e.g. [true, true, false]")
    for key in ("shear_rate", "strain"):
        if getattr(per, key) != 0.0 and not (per.axes[0] and per.axes[1]):
            raise PresetError(f"periodic.{key}", "Lees-Edwards shear slides the images along x "
                              "across y: it needs axes x and y periodic, got axes "
                              f"{[bool(a) for a in per.axes]}")
    for i, o in enumerate(objects):
        if not o.simulate:
            continue
        if not isinstance(o, Plane):
            raise PresetError(f"objects[{i}].kind", f"a periodic scene allows only planes (walls "
                              f"along the axes that do not repeat), got {type(o).__struct_config__.tag!r}")
        n = _unit(o.normal)
        for a in range(3):
            if per.axes[a] and abs(n[a]) > 1e-9:
                raise PresetError(f"objects[{i}].normal", f"a wall in a periodic scene must be "
                                  f"parallel to every periodic axis; its normal has a "
                                  f"{'xyz'[a]} component ({n[a]:.3g}) and {'xyz'[a]} is periodic")


def _check_initial(ini: Initial, path):
    explicit = ini.positions is not None or ini.radii is not None
    packing = ini.count is not None or ini.box is not None or ini.radius_mean is not None
    if explicit and packing:
        raise PresetError(path, "give either positions + radii, or count + box + radius_mean, not both")
    if explicit:
        if ini.positions is None or ini.radii is None:
            raise PresetError(path, "positions and radii go together")
        if len(ini.positions) != len(ini.radii):
            raise PresetError(path + ".radii", f"needs one radius per position "
                              f"({len(ini.positions)}), got {len(ini.radii)}")
    elif packing:
        for f in ("count", "box", "radius_mean"):
            if getattr(ini, f) is None:
                raise PresetError(f"{path}.{f}", "required for a random packing")
        _check_box(ini.box, path + ".box")


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _check_object(o, path):
    if o.appearance == "liquid" and isinstance(o, Plane):
        raise PresetError(path + ".appearance", "a plane cannot be liquid (a liquid needs a closed "
                          "body: a sphere or a container)")
    if isinstance(o, Plane) and not np.linalg.norm(o.normal) > 0:
        raise PresetError(path + ".normal", "must be a non-zero vector")
    if isinstance(o, Box):
        _check_box((o.min, o.max), path)
    if isinstance(o, Convex):
        h = np.array(o.planes, dtype=float).reshape(-1, 4)
        if len(h) < 4:
            raise PresetError(path + ".planes", f"a closed convex container needs at least 4 "
                              f"planes, got {len(h)}")
        if not np.all(np.linalg.norm(h[:, :3], axis=1) > 0):
            raise PresetError(path + ".planes", "every plane needs a non-zero normal")
        problem = _closed_problem(o.halfspaces())
        if problem:
            raise PresetError(path + ".planes", problem)


def _closed_problem(h: np.ndarray) -> str:
    """'' when the half-spaces ``m . p >= o`` bound a non-empty closed region, else why not."""
    from scipy.optimize import linprog

    A, b = -h[:, :3], -h[:, 3]  # m . p >= o  <=>  -m . p <= -o
    # Largest inscribed ball: maximise t subject to m . p - t >= o (|m| = 1).
    res = linprog(np.r_[0, 0, 0, -1.0], A_ub=np.c_[A, np.ones(len(h))], b_ub=b,
                  bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if res.status == 2:
        return "the half-spaces have no point in common (the container is empty)"
    if res.status == 3:
        return "the half-spaces do not enclose a bounded region (the container is not closed)"
    if res.status != 0 or res.x[3] <= 1e-9:
        return "the container has no interior"
    for a in range(3):
        for sgn in (1.0, -1.0):
            c = np.zeros(3)
            c[a] = sgn
            r = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * 3, method="highs")
            if r.status == 3:
                return "the half-spaces do not enclose a bounded region (the container is not closed)"
    return ""


# ---------------------------------------------------------------------------- initial bubbles

def make_initial_state(ini: Initial) -> FoamState:
    """The bubbles an :class:`Initial` describes; a packing is a jittered lattice (seeded)."""
    if ini.positions is not None:
        return FoamState(np.array(ini.positions, dtype=float).reshape(-1, 3),
                         np.array(ini.radii, dtype=float))
    if ini.count is None or ini.count == 0:
        return FoamState(np.zeros((0, 3)), np.zeros(0))
    rng = np.random.default_rng(ini.seed)
    lo, hi = np.array(ini.box[0], float), np.array(ini.box[1], float)
    ext = hi - lo
    n = ini.count
    a = (np.prod(ext) / n) ** (1 / 3)
    shape = np.maximum(1, np.floor(ext / a)).astype(int)
    while np.prod(shape) < n:
        shape[np.argmin(shape * a / ext)] += 1
    spacing = ext / shape
    cells = np.stack(np.unravel_index(np.arange(np.prod(shape)), shape), axis=1)
    pick = np.sort(rng.choice(len(cells), size=n, replace=False))
    pos = lo + (cells[pick] + 0.5 + rng.uniform(-0.25, 0.25, (n, 3))) * spacing
    radii = sample_radii(rng, n, ini.radius_mean, ini.radius_std)
    return FoamState(pos, radii)


def sample_radii(rng, n, mean, std, rmin=None, rmax=None) -> np.ndarray:
    """Normal radii clipped to [rmin, rmax] (defaults: mean -+ 3 std, and at least mean / 10)."""
    lo = rmin if rmin is not None else max(mean / 10, mean - 3 * std)
    hi = rmax if rmax is not None else mean + 3 * std
    r = rng.normal(mean, std, n) if std > 0 else np.full(n, float(mean))
    return np.clip(r, lo, max(lo, hi))
