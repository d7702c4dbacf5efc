"""Problem data: the beam, its treatment, its load and its discretisation.

Everything here is plain data in SI units (m, kg, s, Pa, rad/s, m/V). A
problem is read from a TOML file by :func:`load_problem`, which converts
quantities with units through pint and validates every value; errors are
raised as :class:`ProblemError` naming the key and the rule it breaks.

Layer numbering follows the Baz model: 1 = constraining (piezoelectric)
layer, 2 = viscoelastic core, 3 = base beam.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

SUPPORTS = ("clamped-free", "pinned-pinned", "clamped-clamped")
CORE_MODELS = ("complex", "kelvin-voigt")
LAYER_ROOTS = ("clamped", "free")
LAYER_TIPS = ("free", "tied")
ACTUATOR_KINDS = ("tip-moment",)
EXCITATION_KINDS = ("tip-force", "distributed")


class ProblemError(ValueError):
    """A problem file or problem argument breaks a rule; the message names the key."""


@dataclass(frozen=True)
class Beam:
    """Geometry and supports.

    Attributes
    ----------
    length, width : float
        L and b [m].
    supports : str
        ``"clamped-free"`` (cantilever), ``"pinned-pinned"`` or ``"clamped-clamped"``.
    tip_mass : float
        Rigid tip body mass Mt [kg] (clamped-free only).
    tip_rotary_inertia : float
        Rotary inertia Jt of the tip body about the beam end [kg m^2].
    """

    length: float
    width: float
    supports: str = "clamped-free"
    tip_mass: float = 0.0
    tip_rotary_inertia: float = 0.0


@dataclass(frozen=True)
class Layer:
    """An elastic layer (the base beam, layer 3)."""

    thickness: float  # h [m]
    youngs_modulus: float  # E [Pa]
    density: float  # rho [kg/m^3]


@dataclass(frozen=True)
class Core:
    """Viscoelastic core (layer 2).

    ``model = "complex"`` means G* = G2 (1 + i eta) in the frequency domain;
    time-domain models always use the Kelvin-Voigt equivalent at
    ``reference_frequency`` [rad/s]: tau = G2 (gamma + eta / omega_ref * gamma_t).
    """

    thickness: float  # h2 [m]
    shear_modulus: float  # G2, storage [Pa]
    loss_factor: float  # eta [-]
    density: float  # rho2 [kg/m^3]
    model: str = "complex"
    reference_frequency: float | None = None  # omega_ref [rad/s]


@dataclass(frozen=True)
class ConstrainingLayer:
    """Piezoelectric constraining layer (layer 1).

    ``root``: ``"clamped"`` (u1(0) = 0) or ``"free"``; ``tip``: ``"free"``
    (no axial stress at x = L) or ``"tied"`` to the rigid tip body / wall
    (zero core shear at x = L: u1(L) = u3(L) - h w_x(L)).
    """

    thickness: float  # h1 [m]
    youngs_modulus: float  # E1 [Pa]
    density: float  # rho1 [kg/m^3]
    root: str = "clamped"
    tip: str = "free"
    d31: float | None = None  # [m/V]; eps = d31 V / h1
    max_strain: float | None = None  # [-]
    max_voltage: float | None = None  # [V]


@dataclass(frozen=True)
class Actuator:
    """A film bonded without a core, acting as a tip moment M = alpha V [N m].

    The film's own stiffness and mass are not added to the beam (Plump's
    model); its properties, when given, derive alpha = E_p d31 b (h_b + h_p)/2.
    """

    kind: str = "tip-moment"
    moment_constant: float | None = None  # alpha [N m / V]
    film_thickness: float | None = None  # [m]
    film_youngs_modulus: float | None = None  # [Pa]
    film_density: float | None = None  # [kg/m^3]
    d31: float | None = None  # [m/V]
    max_voltage: float | None = None  # [V]


@dataclass(frozen=True)
class Excitation:
    """Harmonic load: ``"tip-force"`` amplitude in N, ``"distributed"`` a
    uniform line load in N/m; ``frequency`` is angular [rad/s]."""

    kind: str = "tip-force"
    amplitude: float = 1.0
    frequency: float = 0.0


@dataclass(frozen=True)
class Discretisation:
    """``n_modes``: Ritz shape functions per field (None: converged default)."""

    n_modes: int | None = None
    axial_inertia: bool = False


@dataclass(frozen=True)
class Problem:
    """A complete problem. ``core`` and ``constraining_layer`` are both given
    (an ACLD/PCLD treatment) or both None (a bare beam, optionally with a
    bonded-film ``actuator``)."""

    name: str
    beam: Beam
    base: Layer
    core: Core | None = None
    constraining_layer: ConstrainingLayer | None = None
    actuator: Actuator | None = None
    excitation: Excitation | None = None
    discretisation: Discretisation = field(default_factory=Discretisation)
    description: str = ""

    @property
    def has_treatment(self) -> bool:
        return self.core is not None

    def replace(self, **changes: Any) -> "Problem":
        """Copy with changes; dotted keys reach into sections,
        e.g. ``p.replace(**{"core.shear_modulus": 1e6})``. Validated."""
        sections: dict[str, dict[str, Any]] = {}
        top: dict[str, Any] = {}
        for key, value in changes.items():
            if "." in key:
                sec, name = key.split(".", 1)
                sections.setdefault(sec, {})[name] = value
            else:
                top[key] = value
        for sec, vals in sections.items():
            current = getattr(self, sec, None)
            if current is None or not dataclasses.is_dataclass(current):
                raise ProblemError(f"[{sec}]: no such section in problem {self.name!r}")
            try:
                top[sec] = dataclasses.replace(current, **vals)
            except TypeError as exc:
                raise ProblemError(f"[{sec}]: {exc}") from None
        new = dataclasses.replace(self, **top)
        validate(new)
        return new


# --------------------------------------------------------------------------
# Reading and validation
# --------------------------------------------------------------------------

# key -> (dimension pint must find, kind); kind: "positive", "nonnegative",
# "choice:<tuple name>", "text", "int", "bool", "real" (any finite number).
_SCHEMA: dict[str, dict[str, tuple[str | None, str]]] = {
    "problem": {"name": (None, "text"), "description": (None, "text")},
    "beam": {
        "length": ("[length]", "positive"),
        "width": ("[length]", "positive"),
        "supports": (None, "choice:SUPPORTS"),
        "tip_mass": ("[mass]", "nonnegative"),
        "tip_rotary_inertia": ("[mass] * [length] ** 2", "nonnegative"),
    },
    "base": {
        "thickness": ("[length]", "positive"),
        "youngs_modulus": ("[pressure]", "positive"),
        "density": ("[density]", "positive"),
    },
    "core": {
        "thickness": ("[length]", "positive"),
        "shear_modulus": ("[pressure]", "positive"),
        "loss_factor": ("", "nonnegative"),
        "density": ("[density]", "nonnegative"),
        "model": (None, "choice:CORE_MODELS"),
        "reference_frequency": ("angular", "positive"),
    },
    "constraining_layer": {
        "thickness": ("[length]", "positive"),
        "youngs_modulus": ("[pressure]", "positive"),
        "density": ("[density]", "nonnegative"),
        "root": (None, "choice:LAYER_ROOTS"),
        "tip": (None, "choice:LAYER_TIPS"),
        "d31": ("[length] / [electric_potential]", "real"),
        "max_strain": ("", "positive"),
        "max_voltage": ("[electric_potential]", "positive"),
    },
    "actuator": {
        "kind": (None, "choice:ACTUATOR_KINDS"),
        "moment_constant": ("[force] * [length] / [electric_potential]", "real"),
        "film_thickness": ("[length]", "positive"),
        "film_youngs_modulus": ("[pressure]", "positive"),
        "film_density": ("[density]", "nonnegative"),
        "d31": ("[length] / [electric_potential]", "real"),
        "max_voltage": ("[electric_potential]", "positive"),
    },
    "excitation": {
        "kind": (None, "choice:EXCITATION_KINDS"),
        "amplitude": ("load", "real"),
        "frequency": ("angular", "nonnegative"),
    },
    "discretisation": {"n_modes": (None, "int"), "axial_inertia": (None, "bool")},
}
_REQUIRED = {
    "problem": ("name",),
    "beam": ("length", "width"),
    "base": ("thickness", "youngs_modulus", "density"),
    "core": ("thickness", "shear_modulus", "loss_factor", "density"),
    "constraining_layer": ("thickness", "youngs_modulus", "density"),
    "actuator": (),
    "excitation": ("kind", "amplitude", "frequency"),
    "discretisation": (),
}
_CHOICES = {
    "SUPPORTS": SUPPORTS,
    "CORE_MODELS": CORE_MODELS,
    "LAYER_ROOTS": LAYER_ROOTS,
    "LAYER_TIPS": LAYER_TIPS,
    "ACTUATOR_KINDS": ACTUATOR_KINDS,
    "EXCITATION_KINDS": EXCITATION_KINDS,
}
_SECTION_CLASSES = {
    "beam": Beam,
    "base": Layer,
    "core": Core,
    "constraining_layer": ConstrainingLayer,
    "actuator": Actuator,
    "excitation": Excitation,
    "discretisation": Discretisation,
}
_UNITS_HELP = {
    "[length]": "m",
    "[mass]": "kg",
    "[pressure]": "Pa",
    "[density]": "kg/m^3",
    "": "dimensionless",
}

_ureg = None


def _registry():
    # pint's registry takes ~0.3 s to build: only pay when a string with units appears.
    global _ureg
    if _ureg is None:
        import pint

        _ureg = pint.UnitRegistry()
    return _ureg


def _nearest(name: str, options) -> str:
    match = difflib.get_close_matches(name, list(options), n=1, cutoff=0.5)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _quantity(where: str, value: Any, dim: str, excitation_kind: str | None) -> float:
    """Convert a float or a string with units to an SI float, checking the dimension."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ProblemError(f"{where}: expected a number or a string with units, got {value!r}")
    if dim == "load":
        dim = "[force] / [length]" if excitation_kind == "distributed" else "[force]"
    if isinstance(value, (int, float)):
        number = float(value)
    else:
        ureg = _registry()
        try:
            q = ureg.Quantity(value)
        except Exception as exc:  # pint raises several unrelated types
            raise ProblemError(f"{where}: cannot read {value!r} as a quantity ({exc})") from None
        if dim == "angular":
            # pint treats rad as dimensionless, so "1 Hz" would silently become 1 rad/s.
            if not q.check("[frequency]"):
                raise ProblemError(f"{where}: {value!r} is not a frequency (give rad/s or Hz)")
            number = float(q.to("rad/s").magnitude)
            if "hertz" in str(q.units):
                number *= 2.0 * math.pi
        elif not q.check(dim or "[]"):
            want = _UNITS_HELP.get(dim, dim)
            raise ProblemError(f"{where}: {value!r} has the wrong units (expected {want})")
        else:
            number = float(q.to_base_units().magnitude) if dim else float(q.to("").magnitude)
    if not math.isfinite(number):
        raise ProblemError(f"{where}: must be finite, got {value!r}")
    return number


def _check_sign(where: str, number: float, kind: str) -> None:
    if kind == "positive" and not number > 0:
        raise ProblemError(f"{where}: must be > 0, got {number:g}")
    if kind == "nonnegative" and not number >= 0:
        raise ProblemError(f"{where}: must be >= 0, got {number:g}")


def _read_section(sec: str, raw: dict[str, Any], excitation_kind: str | None) -> dict[str, Any]:
    schema = _SCHEMA[sec]
    if not isinstance(raw, dict):
        raise ProblemError(f"[{sec}]: must be a table of keys")
    for key in _REQUIRED[sec]:
        if key not in raw:
            raise ProblemError(f"[{sec}] {key}: missing (required)")
    out: dict[str, Any] = {}
    for key, value in raw.items():
        where = f"[{sec}] {key}"
        if key not in schema:
            raise ProblemError(f"{where}: unknown key{_nearest(key, schema)}")
        dim, kind = schema[key]
        if kind == "text":
            if not isinstance(value, str):
                raise ProblemError(f"{where}: must be a string")
            out[key] = value
        elif kind.startswith("choice:"):
            options = _CHOICES[kind.split(":", 1)[1]]
            if value not in options:
                raise ProblemError(
                    f"{where}: must be one of {', '.join(map(repr, options))}, got {value!r}"
                    + (_nearest(value, options) if isinstance(value, str) else "")
                )
            out[key] = value
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ProblemError(f"{where}: must be a whole number, got {value!r}")
            out[key] = value
        elif kind == "bool":
            if not isinstance(value, bool):
                raise ProblemError(f"{where}: must be true or false, got {value!r}")
            out[key] = value
        else:
            number = _quantity(where, value, dim, excitation_kind)
            _check_sign(where, number, kind)
            out[key] = number
    return out


def problem_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> Problem:
    """Build and validate a :class:`Problem` from a parsed TOML mapping."""
    for sec in data:
        if sec not in _SCHEMA:
            raise ProblemError(f"[{sec}]: unknown section{_nearest(sec, _SCHEMA)}")
    for sec in ("problem", "beam", "base"):
        if sec not in data:
            raise ProblemError(f"[{sec}]: missing section (required)")
    exc_kind = data.get("excitation", {}).get("kind") if isinstance(data.get("excitation"), dict) else None
    sections = {sec: _read_section(sec, raw, exc_kind) for sec, raw in data.items()}
    meta = sections.pop("problem")
    objects = {sec: _SECTION_CLASSES[sec](**vals) for sec, vals in sections.items()}
    problem = Problem(name=meta["name"], description=meta.get("description", ""), **objects)
    validate(problem)
    return problem


def load_problem(path: str | Path) -> Problem:
    """Read a problem TOML file (see ``problems/README.md`` for the keys)."""
    path = Path(path)
    if not path.is_file():
        raise ProblemError(f"{path}: no such problem file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{path}: not valid TOML ({exc})") from None
    try:
        return problem_from_dict(data, source=str(path))
    except ProblemError as exc:
        raise ProblemError(f"{path.name}: {exc}") from None


def validate(p: Problem) -> None:
    """Rules that span keys or apply to problems built in Python."""
    for sec in ("beam", "base", "core", "constraining_layer", "actuator", "excitation"):
        obj = getattr(p, sec)
        if obj is None:
            continue
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ProblemError(f"[{sec}] {f.name}: must be finite, got {v!r}")
            rule = _SCHEMA[sec].get(f.name, (None, ""))[1]
            if isinstance(v, (int, float)) and not isinstance(v, bool) and rule in ("positive", "nonnegative"):
                _check_sign(f"[{sec}] {f.name}", float(v), rule)
    b = p.beam
    if b.supports not in SUPPORTS:
        raise ProblemError(f"[beam] supports: must be one of {', '.join(map(repr, SUPPORTS))}, got {b.supports!r}")
    if b.supports != "clamped-free" and (b.tip_mass > 0 or b.tip_rotary_inertia > 0):
        raise ProblemError(f"[beam] tip_mass: a tip mass or inertia needs supports = 'clamped-free', not {b.supports!r}")
    if (p.core is None) != (p.constraining_layer is None):
        have, missing = ("core", "constraining_layer") if p.core is not None else ("constraining_layer", "core")
        raise ProblemError(f"[{missing}]: missing section ([{have}] needs it; give both or neither)")
    if p.core is not None:
        if p.core.model == "kelvin-voigt" and p.core.reference_frequency is None:
            raise ProblemError("[core] reference_frequency: required when model = 'kelvin-voigt'")
        cl = p.constraining_layer
        if b.supports == "pinned-pinned" and (cl.root != "free" or cl.tip != "free"):
            raise ProblemError(
                "[constraining_layer] root: a pinned-pinned beam has the layer ends free of axial stress"
                " (root = 'free', tip = 'free')"
            )
        if cl.max_strain is not None and cl.max_voltage is not None:
            raise ProblemError("[constraining_layer] max_voltage: give max_strain or max_voltage, not both")
        if cl.max_voltage is not None and cl.d31 is None:
            raise ProblemError("[constraining_layer] max_voltage: needs d31 to convert voltage to strain")
    if p.actuator is not None:
        a = p.actuator
        if p.core is not None:
            raise ProblemError("[actuator]: a bonded-film actuator is for a beam without a core")
        film = (a.film_thickness, a.film_youngs_modulus, a.d31)
        if a.moment_constant is None and None in film:
            raise ProblemError(
                "[actuator] moment_constant: missing (or give film_thickness, film_youngs_modulus and d31 to derive it)"
            )
    n = p.discretisation.n_modes
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ProblemError(f"[discretisation] n_modes: must be a whole number >= 1, got {n!r}")


def derived_moment_constant(p: Problem) -> float | None:
    """alpha = E_p d31 b (h_b + h_p) / 2 [N m/V] from the film data, or None."""
    a = p.actuator
    if a is None or None in (a.film_thickness, a.film_youngs_modulus, a.d31):
        return None
    return a.film_youngs_modulus * a.d31 * p.beam.width * (p.base.thickness + a.film_thickness) / 2.0


def moment_constant(p: Problem) -> float:
    """The tip-moment constant used by the model: measured if given, else derived."""
    a = p.actuator
    if a is None:
        raise ProblemError(f"[actuator]: problem {p.name!r} has no bonded-film actuator")
    return a.moment_constant if a.moment_constant is not None else derived_moment_constant(p)
