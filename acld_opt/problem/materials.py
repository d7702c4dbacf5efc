"""Viscoelastic material models of the core: the complex shear modulus G*(omega) [Pa].

A :class:`Material` is a modulus law (one frozen dataclass per model) plus what turns it into the
core's shear modulus: the quantity the law gives (``"shear"``, or ``"young"`` with a Poisson ratio:
G = E / (2 (1 + nu))), an optional temperature shift law (:class:`WLF`, :class:`Arrhenius`: the
modulus at temperature T is the law at the reduced frequency a_T omega) and the source of the data.

Laws (omega in rad/s, s = i omega; every ``modulus(omega)`` is a numpy function returning a complex
ndarray of G' + i G'' = G' (1 + i eta)):

* :class:`Constant`: G' (1 + i eta), the ``[core] shear_modulus``/``loss_factor`` form;
* :class:`Table`: G' and eta measured at increasing frequencies; ``"log"`` interpolation takes log G'
  and eta linear in log f, ``"linear"`` both linear in f; outside the table the end values are held
  and a warning names the material and its range (once per material and end);
* :class:`FractionalZener`: (G0 + Ginf (s tau)^a) / (1 + (s tau)^a), 0 < a <= 1 (a = 1: the standard
  linear solid), G0 < Ginf;
* :class:`GHM`: G0 (1 + sum alpha_k (s^2 + 2 zeta_k w_k s) / (s^2 + 2 zeta_k w_k s + w_k^2));
* :class:`ADF`: G0 (1 + sum Delta_k s / (s + Omega_k));
* :class:`Prony`: G_inf + sum g_k s tau_k / (1 + s tau_k).

GHM, ADF and Prony are rational in s: their :meth:`poles_residues` give what a time-domain core
with internal variables needs (state-space realisation, not built here). ``derivative(omega)`` is a
central difference of ``modulus`` (for a Newton step); the laws are plain numpy, so a CasADi
function of omega can be had by writing the same formula on ``casadi.SX`` (``FractionalZener`` and
the rational laws are closed forms; a table is piecewise).

Bundled materials live in ``materials/`` (``acld_opt._materials`` in a wheel); each cites its
source, and a material file without ``source`` is refused. Reading (``[core.modulus]`` tables and
material files, with units) is in :mod:`acld_opt.problem.reader` (``read_modulus``,
``load_material``); this module holds the models only. File format: ``docs/materials.md``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bundled import data_folder, names
from .schema import ProblemError, first_bending_frequency  # noqa: F401 -- re-exported (Problem.replace uses it)

MODELS = ("constant", "table", "fractional-zener", "ghm", "adf", "prony")
QUANTITIES = ("shear", "young")
INTERPOLATIONS = ("log", "linear")
SHIFT_LAWS = ("wlf", "arrhenius")
GAS_CONSTANT = 8.314462618  # J/(mol K)

_WARNED: set[tuple] = set()  # (material, its table's frequencies, 'below' | 'above'): warned once


# --------------------------------------------------------------------------
# modulus laws
# --------------------------------------------------------------------------
def _omega(omega) -> np.ndarray:
    return np.asarray(omega, dtype=float)


@dataclass(frozen=True)
class Constant:
    """G' (1 + i eta), independent of frequency."""

    storage: float
    loss_factor: float

    def modulus(self, omega, name: str = "") -> np.ndarray:
        w = _omega(omega)
        return np.full(w.shape, self.storage * (1.0 + 1j * self.loss_factor), dtype=complex)


@dataclass(frozen=True)
class Table:
    """Storage modulus and loss factor at ``frequency`` [rad/s, strictly increasing]."""

    frequency: tuple[float, ...]
    storage: tuple[float, ...]
    loss_factor: tuple[float, ...]
    interpolation: str = "log"

    def modulus(self, omega, name: str = "") -> np.ndarray:
        w = _omega(omega)
        f, gs, eta = (np.asarray(v, dtype=float) for v in (self.frequency, self.storage, self.loss_factor))
        for side, outside, at in (("below", w < f[0], f[0]), ("above", w > f[-1], f[-1])):
            if np.any(outside) and (name, self.frequency, side) not in _WARNED:
                _WARNED.add((name, self.frequency, side))
                warnings.warn(
                    f"material {name!r}: {float(np.min(w) if side == 'below' else np.max(w)):.4g} rad/s is {side}"
                    f" its table ({f[0] / (2 * math.pi):.4g} to {f[-1] / (2 * math.pi):.4g} Hz); the end value at"
                    f" {at / (2 * math.pi):.4g} Hz is held (no extrapolation)",
                    stacklevel=3,
                )
        wc = np.clip(w, f[0], f[-1])
        i = np.clip(np.searchsorted(f, wc, side="right") - 1, 0, f.size - 2)
        if self.interpolation == "log":
            t = np.log(wc / f[i]) / np.log(f[i + 1] / f[i])
            g1 = gs[i] * (gs[i + 1] / gs[i]) ** t  # log G' linear in log f (exact at the rows and on a flat run)
        else:
            t = (wc - f[i]) / (f[i + 1] - f[i])
            g1 = gs[i] + t * (gs[i + 1] - gs[i])
        e1 = eta[i] + t * (eta[i + 1] - eta[i])
        return g1 * (1.0 + 1j * e1)


@dataclass(frozen=True)
class FractionalZener:
    """(G0 + Ginf (i omega tau)^a) / (1 + (i omega tau)^a)."""

    relaxed: float  # G0 [Pa]
    unrelaxed: float  # Ginf [Pa]
    relaxation_time: float  # tau [s]
    order: float  # a, 0 < a <= 1

    def modulus(self, omega, name: str = "") -> np.ndarray:
        w = _omega(omega)
        z = (w * self.relaxation_time) ** self.order * np.exp(0.5j * math.pi * self.order)
        return (self.relaxed + self.unrelaxed * z) / (1.0 + z)


@dataclass(frozen=True)
class GHM:
    """Golla-Hughes-McTavish mini-oscillators: G0 (1 + sum alpha_k (s^2 + 2 zeta_k w_k s)/(s^2 + 2 zeta_k w_k s + w_k^2))."""

    static_modulus: float
    alpha: tuple[float, ...]
    zeta: tuple[float, ...]
    frequency: tuple[float, ...]  # w_k [rad/s]

    def modulus(self, omega, name: str = "") -> np.ndarray:
        s = 1j * _omega(omega)
        total = np.ones(s.shape, dtype=complex)
        for a, z, wk in zip(self.alpha, self.zeta, self.frequency):
            total = total + a * (s * s + 2 * z * wk * s) / (s * s + 2 * z * wk * s + wk * wk)
        return self.static_modulus * total

    def poles_residues(self):
        """(G_inf-like direct term, poles, residues) of the rational form G(s) = d + sum r / (s - p)."""
        d, poles, res = self.static_modulus * (1 + sum(self.alpha)), [], []
        for a, z, wk in zip(self.alpha, self.zeta, self.frequency):
            # alpha (s^2 + 2 z w s)/(s^2 + 2 z w s + w^2) = alpha - alpha w^2 / ((s - p1)(s - p2))
            p1, p2 = np.roots([1.0, 2 * z * wk, wk * wk]).astype(complex)
            for p, q in ((p1, p2), (p2, p1)):
                poles.append(p)
                res.append(-self.static_modulus * a * wk * wk / (p - q))  # zeta = 1 (a double pole) gives inf
        return d, np.array(poles), np.array(res)


@dataclass(frozen=True)
class ADF:
    """Anelastic displacement fields: G0 (1 + sum Delta_k s / (s + Omega_k))."""

    static_modulus: float
    delta: tuple[float, ...]
    frequency: tuple[float, ...]  # Omega_k [rad/s]

    def modulus(self, omega, name: str = "") -> np.ndarray:
        s = 1j * _omega(omega)
        total = np.ones(s.shape, dtype=complex)
        for dk, om in zip(self.delta, self.frequency):
            total = total + dk * s / (s + om)
        return self.static_modulus * total

    def poles_residues(self):
        g0 = self.static_modulus
        return (g0 * (1 + sum(self.delta)), -np.asarray(self.frequency, float),
                np.array([-g0 * dk * om for dk, om in zip(self.delta, self.frequency)]))  # fmt: skip


@dataclass(frozen=True)
class Prony:
    """G_inf + sum g_k s tau_k / (1 + s tau_k) (a generalised Maxwell solid)."""

    equilibrium_modulus: float
    moduli: tuple[float, ...]
    relaxation_times: tuple[float, ...]

    def modulus(self, omega, name: str = "") -> np.ndarray:
        s = 1j * _omega(omega)
        total = np.full(s.shape, self.equilibrium_modulus, dtype=complex)
        for g, tau in zip(self.moduli, self.relaxation_times):
            total = total + g * s * tau / (1 + s * tau)
        return total

    def poles_residues(self):
        d = self.equilibrium_modulus + sum(self.moduli)
        return (d, np.array([-1.0 / t for t in self.relaxation_times]),
                np.array([-g / t for g, t in zip(self.moduli, self.relaxation_times)]))  # fmt: skip


# --------------------------------------------------------------------------
# temperature shift laws
# --------------------------------------------------------------------------
#: Largest |log10 a_T| a shift law may give: beyond it the reduced frequency a_T omega (and its square,
#: which the rational laws form) leaves floating point for frequencies a problem uses (1e-3 to 1e8 rad/s).
#: A shift that large means a temperature far outside the range over which a shift law is fitted to
#: measurements (for WLF, typically one near its pole T = Tref - C2).
MAX_LOG10_SHIFT = 100.0


def _kelvin(temperature: float) -> str:
    return f"{temperature:.6g} K ({temperature - 273.15:.6g} degC)"


@dataclass(frozen=True)
class WLF:
    """Williams-Landel-Ferry: log10 a_T = -C1 (T - Tref) / (C2 + T - Tref)."""

    C1: float
    C2: float  # [K]
    reference_temperature: float  # [K]

    def log10_factor(self, temperature: float) -> float:
        """log10 a_T; refused (ProblemError, no key: the caller names it) at or below the pole T = Tref - C2."""
        dT = temperature - self.reference_temperature
        if not self.C2 + dT > 0:
            raise ProblemError(f"WLF needs C2 + T - Tref > 0 (the law's pole is at T = Tref - C2 ="
                               f" {_kelvin(self.reference_temperature - self.C2)}), got C2 + T - Tref ="
                               f" {self.C2 + dT:g} K at T = {_kelvin(temperature)}")  # fmt: skip
        return -self.C1 * dT / (self.C2 + dT)

    def pole(self) -> float:
        """The temperature [K] where WLF diverges, Tref - C2."""
        return self.reference_temperature - self.C2

    def factor(self, temperature: float) -> float:
        return _power_of_ten(self.log10_factor(temperature), self, temperature)


@dataclass(frozen=True)
class Arrhenius:
    """ln a_T = (E_a / R) (1/T - 1/Tref)."""

    activation_energy: float  # [J/mol]
    reference_temperature: float  # [K]

    def log10_factor(self, temperature: float) -> float:
        return (self.activation_energy / GAS_CONSTANT * (1.0 / temperature - 1.0 / self.reference_temperature)
                / math.log(10.0))  # fmt: skip

    def factor(self, temperature: float) -> float:
        return _power_of_ten(self.log10_factor(temperature), self, temperature)


def _power_of_ten(log10: float, law, temperature: float) -> float:
    """10**log10 of a shift law, refused (ProblemError, no key) beyond MAX_LOG10_SHIFT decades."""
    if not abs(log10) <= MAX_LOG10_SHIFT:
        near = ""
        if isinstance(law, WLF):
            near = (f", {temperature - law.pole():.3g} K above the law's pole T = Tref - C2 ="
                    f" {_kelvin(law.pole())}")  # fmt: skip
        raise ProblemError(f"the {type(law).__name__} shift factor at T = {_kelvin(temperature)} is a_T ="
                           f" 10^{log10:.4g}{near}; at most {MAX_LOG10_SHIFT:g} decades of shift are accepted (the"
                           " temperature is far outside the range a shift law is fitted over)")  # fmt: skip
    return 10.0**log10


# --------------------------------------------------------------------------
# a material
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """A core material: ``law`` (a modulus law above), giving ``quantity`` ("shear" or "young").

    ``shear_modulus(omega, temperature)`` is the complex shear modulus [Pa] at angular frequency
    omega [rad/s]: the law at the reduced frequency a_T omega, divided by 2 (1 + nu) for a Young's
    modulus law.
    """

    name: str
    law: Any
    quantity: str = "shear"
    poisson_ratio: float | None = None
    shift: Any = None
    source: str = ""
    density: float | None = None
    description: str = field(default="", compare=False)

    @property
    def model(self) -> str:
        return _MODEL_NAMES[type(self.law)]

    @property
    def frequency_dependent(self) -> bool:
        return not isinstance(self.law, Constant)

    @property
    def has_shear_modulus(self) -> bool:
        """False for a Young's-modulus law without a Poisson ratio (usable by a free layer, not a core)."""
        return self.quantity != "young" or self.poisson_ratio is not None

    def shift_factor(self, temperature: float | None) -> float:
        if temperature is None or self.shift is None:
            return 1.0
        return self.shift.factor(float(temperature))

    def shear_modulus(self, omega, temperature: float | None = None) -> np.ndarray:
        """G*(omega) [Pa], complex ndarray of the shape of omega (a Young's-modulus law needs its
        ``poisson_ratio``; a free layer takes a Young's law without one, see :attr:`has_shear_modulus`)."""
        g = self.law.modulus(_omega(omega) * self.shift_factor(temperature), self.name)
        if self.quantity == "young":
            if self.poisson_ratio is None:
                raise ProblemError(f"material {self.name!r}: a Young's modulus without poisson_ratio gives no shear"
                                   " modulus (G = E / (2 (1 + nu)))")  # fmt: skip
            g = g / (2.0 * (1.0 + self.poisson_ratio))
        return g

    def derivative(self, omega, temperature: float | None = None, rel_step: float = 1e-6) -> np.ndarray:
        """dG*/domega [Pa s] by a central difference (for Newton steps on the modal frequency)."""
        w = _omega(omega)
        h = rel_step * np.maximum(np.abs(w), 1e-3)
        return (self.shear_modulus(w + h, temperature) - self.shear_modulus(w - h, temperature)) / (2 * h)

    def range_hz(self) -> tuple[float, float] | None:
        """(lowest, highest) frequency of a table [Hz] (None for a closed-form law)."""
        if isinstance(self.law, Table):
            return self.law.frequency[0] / (2 * math.pi), self.law.frequency[-1] / (2 * math.pi)
        return None


_MODEL_NAMES = {Constant: "constant", Table: "table", FractionalZener: "fractional-zener", GHM: "ghm", ADF: "adf",
                Prony: "prony"}  # fmt: skip


# --------------------------------------------------------------------------
# material files and the bundled materials
# --------------------------------------------------------------------------
def materials_dir() -> Path | None:
    """The folder of the bundled materials (``materials/``, shipped as ``acld_opt._materials``)."""
    return data_folder("_materials", "materials")


def bundled_materials() -> list[str]:
    return names(materials_dir())
