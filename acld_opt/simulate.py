"""Numeric time-domain simulator of the beam's closed loops (numpy/scipy only).

This module is the independent checker of the CasADi model: it takes the
plant as plain matrices (:class:`Plant`, copied once out of a
``StateSpaceModel``) and never imports CasADi or evaluates a CasADi function.

Plant:   x' = A x + B u,   y = C x + D u + E u'   (named outputs y).

Sign convention (every feedback law here): **negative feedback**,
``u = -gain * y``. ``proportional(output="tip_displacement", gain=Kg,
input="strain")`` means eps = -Kg w(L). With the strain input the static tip
sensitivity c = dw(L)/d eps is negative (physics notes, section 2), so a law
that *opposes* deflection has Kg < 0 and Kg > 0 is positive feedback. A
python-control controller K(s) is applied as u = -K(s) y, as in
``control.feedback``. User callables return u itself (no sign applied).

How runs are advanced (``method``):

* ``"exact"`` -- the closed loop, together with a linear generator of the
  harmonic and step excitations, is one linear system z' = F z per switching
  mode; it is advanced by z(t + h) = expm(F h) z(t), exact to round-off, so the
  very fast core-slip poles (about -5e7 1/s) cost nothing. Switching laws
  (sign, saturation, dead zone) are piecewise affine: the switching times are
  located by root finding on the exact flow, and Filippov sliding on a sign
  law's switching surface is followed exactly with the equivalent control.
* ``"sampled"`` -- sampled-data control with a zero-order hold: the plant and
  the excitation generator are advanced exactly over each sampling interval.
* ``"ivp"`` -- ``scipy.integrate.solve_ivp`` (Radau by default, for the
  stiffness) for user callables, or any loop on request.

Unstable runs stop when the plant's energy norm sqrt(T + U) exceeds
``growth_limit`` times its maximum over the first half of the run so far
(never by overflow); the result then has ``stable = False``, ``stopped_at``
and an estimated ``growth_rate``. Linear loops are also checked by their
closed-loop eigenvalues before the run.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

ENERGY_NAMES = ("T", "U1", "U2", "U3", "R", "V")
_RATE_OF = {"tip_displacement": "tip_velocity", "tip_slope": "tip_slope_rate", "u1_tip": "u1_tip_rate"}


class SimulationError(ValueError):
    """A loop or loading the simulator refuses; the message says why."""


# ----------------------------------------------------------------------------
# The plant as plain matrices
# ----------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Plant:
    """First-order plant x' = A x + B u with named outputs, as numpy arrays.

    Attributes
    ----------
    A : ndarray, (n, n)
        State matrix [1/s]; x = [a, a', c] (Ritz coordinates with inertia, their
        rates, core slips).
    B : ndarray, (n, m)
        Input matrix; columns named by ``inputs`` (strain [-], tip_force [N],
        line_load [N/m], tip_moment [N m], voltage [V]).
    inputs : tuple of str
    output_maps : dict of str -> (C, D, E)
        Each output y = C x + D u + E u' (2-D arrays, one row per signal):
        ``tip_displacement`` [m], ``tip_velocity`` [m/s], ``tip_slope`` [rad],
        ``tip_slope_rate`` [rad/s], ``u1_tip`` [m], ``u1_tip_rate`` [m/s],
        ``w@x`` / ``w_t@x`` at a position x [m], ``w_profile`` (several rows).
    Px, Pu, Vx, Vu, Vdu : ndarray
        Recovery of the Ritz coordinates q = Px x + Pu u and their rates
        q' = Vx x + Vu u + Vdu u'.
    M, K_ext, K_bend, K_shear, C, Bq : ndarray
        Mass, stiffness parts (extension, bending, core shear), Kelvin-Voigt
        core damping, and generalised forces per input (columns ``inputs``).
    n_second_order : int
        Number of coordinates with inertia (the length of a).
    state_coordinates : ndarray of int
        For the position-like states [a, c]: their index in q.
    length : float
        Beam length L [m].
    name : str
    """

    A: np.ndarray
    B: np.ndarray
    inputs: tuple[str, ...]
    output_maps: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]
    Px: np.ndarray
    Pu: np.ndarray
    Vx: np.ndarray
    Vu: np.ndarray
    Vdu: np.ndarray
    M: np.ndarray
    K_ext: np.ndarray
    K_bend: np.ndarray
    K_shear: np.ndarray
    C: np.ndarray
    Bq: np.ndarray
    n_second_order: int
    state_coordinates: np.ndarray
    length: float
    name: str = ""

    @classmethod
    def from_state_space(cls, ss, positions=(), profile=None) -> Plant:
        """Copy the numpy matrices out of an ``acld_opt.statespace.StateSpaceModel``.

        Parameters
        ----------
        ss : StateSpaceModel
        positions : sequence of float
            Stations x [m] at which to add outputs ``w@x`` [m] and ``w_t@x`` [m/s].
        profile : sequence of float, optional
            Stations [m] of the multi-row outputs ``w_profile`` and ``w_t_profile``
            (e.g. for max over x of |w|).
        """
        from .statespace import OUTPUTS  # already imported by whoever built ss

        maps = {}
        for name in OUTPUTS:
            try:
                maps[name] = _clean(ss.output(name))
            except ValueError:  # e.g. u1 outputs of a beam without a constraining layer
                continue
        for x in positions:
            maps[f"w@{x:g}"] = _clean(ss.output("w", x))
            maps[f"w_t@{x:g}"] = _clean(ss.output("w_t", x))
        if profile is not None:
            for kind in ("w", "w_t"):
                rows = [_clean(ss.output(kind, x)) for x in profile]
                maps[f"{kind}_profile"] = tuple(np.vstack([r[i] for r in rows]) for i in range(3))
        mats, model = ss.model.matrices, ss.model
        arrays = {k: np.array(mats[k], dtype=float) for k in ("M", "K_ext", "K_bend", "K_shear", "C")}
        return cls(A=np.array(ss.A, dtype=float), B=np.array(ss.B, dtype=float), inputs=tuple(ss.inputs),
                   output_maps=maps, Px=np.array(ss.Px), Pu=np.array(ss.Pu), Vx=np.array(ss.Vx),
                   Vu=np.array(ss.Vu), Vdu=np.array(ss.Vdu), Bq=np.array(model.input_matrix(ss.inputs)),
                   n_second_order=int(ss.n_second_order),
                   state_coordinates=_state_coordinates(ss.Px, ss.n_second_order),
                   length=float(model.params["L"]), name=model.problem.name, **arrays)  # fmt: skip

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def stiffness(self) -> np.ndarray:
        """K = K_ext + K_bend + K_shear [N/m in Ritz units]."""
        return self.K_ext + self.K_bend + self.K_shear

    def input_index(self, name: str) -> int:
        if name not in self.inputs:
            raise SimulationError(f"input: {name!r} is not an input of this plant {self.inputs}")
        return self.inputs.index(name)

    def output(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C, D, E) of a named output, 2-D (rows = signals)."""
        if name not in self.output_maps:
            raise SimulationError(f"output: unknown {name!r} (this plant has {sorted(self.output_maps)})")
        return self.output_maps[name]

    def coordinates(self, x, u=None, du=None):
        """Ritz coordinates q and rates q' at states ``x`` (rows = times)."""
        x = np.atleast_2d(x)
        u = np.zeros((x.shape[0], self.n_inputs)) if u is None else np.atleast_2d(u)
        du = np.zeros_like(u) if du is None else np.atleast_2d(du)
        q = x @ self.Px.T + u @ self.Pu.T
        return q, x @ self.Vx.T + u @ self.Vu.T + du @ self.Vdu.T

    def energies(self, x, u=None, du=None) -> dict[str, np.ndarray]:
        """Energies as numpy quadratic forms, per row of ``x`` [J, W].

        Returns T (kinetic), U1 (extension of layers 1 and 3), U2 (bending),
        U3 (core shear), R (Rayleigh function of the Kelvin-Voigt core; the
        dissipated power is 2 R) and V = T + U1 + U2 + U3. ``du`` (input rates)
        affects only the condensed axial rates, on which M and C vanish.
        """
        q, qd = self.coordinates(x, u, du)
        quad = lambda X, v: 0.5 * np.einsum("ij,jk,ik->i", v, X, v)
        out = {"T": quad(self.M, qd), "U1": quad(self.K_ext, q), "U2": quad(self.K_bend, q),
               "U3": quad(self.K_shear, q), "R": quad(self.C, qd)}  # fmt: skip
        out["V"] = out["T"] + out["U1"] + out["U2"] + out["U3"]
        return out

    def energy_weight(self) -> np.ndarray:
        """W with x^T W x = T + U at zero input: the norm that detects growth."""
        W = 0.5 * (self.Vx.T @ self.M @ self.Vx + self.Px.T @ self.stiffness @ self.Px)
        return 0.5 * (W + W.T)


def _clean(cde):
    """Output rows as 2-D arrays; E entries at round-off level set to exact zeros."""
    C, D, E = (np.atleast_2d(np.asarray(a, dtype=float)).copy() for a in cde)
    scale = np.maximum(1.0, np.abs(C).max(axis=1, keepdims=True))
    E[np.abs(E) <= 1e-12 * scale] = 0.0
    return C, D, E


def _state_coordinates(Px: np.ndarray, na: int) -> np.ndarray:
    """Index in q of each position-like state (a, then c): the unit rows of Px."""
    nx = Px.shape[1]
    cols = list(range(na)) + list(range(2 * na, nx))
    idx = []
    for j in cols:
        unit = np.flatnonzero((Px[:, j] == 1.0) & (np.count_nonzero(Px, axis=1) == 1))
        idx.append(int(unit[0]) if unit.size else -1)
    return np.array(idx, dtype=int)


def rate_name(output: str) -> str:
    """Name of the time derivative of a displacement-like output
    (tip_displacement -> tip_velocity, w@x -> w_t@x, ...)."""
    if output in _RATE_OF:
        return _RATE_OF[output]
    if output.startswith("w@"):
        return "w_t@" + output[2:]
    raise SimulationError(f"derivative: no rate output for {output!r} (give a displacement-like output)")


# ----------------------------------------------------------------------------
# Excitations and initial conditions
# ----------------------------------------------------------------------------
class _Summable:
    def __add__(self, other):
        return Loading(_items(self) + _items(other))

    __radd__ = __add__


@dataclass(frozen=True)
class Harmonic(_Summable):
    """u_input(t) = amplitude sin(frequency t + phase), frequency [rad/s], phase [rad]."""

    input: str
    amplitude: float
    frequency: float
    phase: float = 0.0


@dataclass(frozen=True)
class Step(_Summable):
    """u_input(t) = amplitude for t >= time [s]."""

    input: str
    amplitude: float
    time: float = 0.0


@dataclass(frozen=True)
class Impulse(_Summable):
    """u_input = strength delta(t - time): strength in input units times s (N s for a force).

    The state jumps by the loop's response to the impulse; the delta itself in
    outputs with feedthrough (D != 0) is not represented in the samples."""

    input: str
    strength: float
    time: float = 0.0


@dataclass(frozen=True, eq=False)
class InitialState(_Summable):
    """Plant state x(0) (and optionally the loop's own states: LTI controller
    states, then input states of rate feedback)."""

    x0: np.ndarray
    loop0: np.ndarray | None = None


@dataclass(frozen=True)
class Loading(_Summable):
    """A sum of excitations and initial conditions."""

    items: tuple = ()


def _items(obj) -> tuple:
    if obj is None or (isinstance(obj, (int, float)) and obj == 0):  # sum() starts at 0
        return ()
    if isinstance(obj, Loading):
        return obj.items
    if isinstance(obj, (list, tuple)):
        return tuple(i for o in obj for i in _items(o))
    return (obj,)


def harmonic(input: str, amplitude: float, frequency: float, phase: float = 0.0) -> Harmonic:
    """Harmonic load a sin(omega t + phase) on ``input`` ('tip_force' [N], 'line_load' [N/m], ...)."""
    return Harmonic(input, float(amplitude), float(frequency), float(phase))


def step(input: str, amplitude: float, time: float = 0.0) -> Step:
    """Step of ``amplitude`` (input units) on ``input`` at ``time`` [s]."""
    return Step(input, float(amplitude), float(time))


def impulse(input: str, strength: float, time: float = 0.0) -> Impulse:
    """Impulse of ``strength`` (input units x s) on ``input`` at ``time`` [s]."""
    return Impulse(input, float(strength), float(time))


def initial_state(x0, loop0=None) -> InitialState:
    """A given plant state vector x(0) (length ``plant.n_states``)."""
    return InitialState(np.asarray(x0, dtype=float), None if loop0 is None else np.asarray(loop0, dtype=float))


def static_deflection(plant: Plant, tip_displacement: float, input: str = "tip_force") -> InitialState:
    """Rest state of the beam held by a static load on ``input``, scaled so the
    tip displacement is ``tip_displacement`` [m]; the load is released at t = 0.

    Solved on the second-order model (K q = Bq f), which is better conditioned
    than A x = -B f with the stiff slip poles.
    """
    j = plant.input_index(input)
    q = np.linalg.solve(plant.stiffness, plant.Bq[:, j])
    x = _state_from_q(plant, q)
    y = (plant.output("tip_displacement")[0] @ x)[0]
    if y == 0.0:
        raise SimulationError(f"static_deflection: {input!r} does not deflect the tip")
    return InitialState(x * (tip_displacement / y))


def mode_shape(plant: Plant, mode, value: float, output: str = "tip_displacement") -> InitialState:
    """Initial state in one mode, scaled so ``output`` equals ``value`` at t = 0.

    Parameters
    ----------
    mode : int or array_like
        int k: the k-th (0-based, by frequency) oscillatory eigenpair of A; x(0) =
        Re(v) with v scaled so that C v = value, so the free response is this
        (damped) mode alone. Array: a Ritz coordinate vector q (e.g. a column of
        ``ModalResult.shapes``; its real part), released from rest.
    value : float
        Initial value of ``output`` (e.g. tip displacement [m]).
    """
    Cy = plant.output(output)[0][0]
    if np.ndim(mode) == 0:
        lam, vec = np.linalg.eig(plant.A)
        osc = np.flatnonzero(lam.imag > 0)
        osc = osc[np.argsort(lam.imag[osc])]
        v = vec[:, osc[int(mode)]]
        return InitialState(np.real(v * (value / (Cy @ v))))
    x = _state_from_q(plant, np.real(np.asarray(mode)))
    return InitialState(x * (value / (Cy @ x)))


def _state_from_q(plant: Plant, q: np.ndarray) -> np.ndarray:
    """State [a, 0, c] of the coordinates q at rest."""
    if np.any(plant.state_coordinates < 0):
        raise SimulationError("plant: cannot map coordinates to states (Px has no unit rows)")
    na, x = plant.n_second_order, np.zeros(plant.n_states)
    vals = q[plant.state_coordinates]
    x[:na], x[2 * na :] = vals[:na], vals[na:]
    return x


# ----------------------------------------------------------------------------
# Feedback laws
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearLaw:
    """u_input = -sum(gain * y_output) over ``terms`` ((output, gain), ...)."""

    input: str
    terms: tuple[tuple[str, float], ...]


@dataclass(frozen=True, eq=False)
class LTILaw:
    """u = -K(s) y for a python-control system K from ``outputs`` to ``inputs``."""

    system: object
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]


@dataclass(frozen=True)
class PiecewiseLaw:
    """u_input = -(slopes[r] s + offsets[r]) with s = sum(weight * y) in region r,
    where breaks[r-1] < s < breaks[r] (breaks ascending)."""

    input: str
    terms: tuple[tuple[str, float], ...]
    breaks: tuple[float, ...]
    slopes: tuple[float, ...]
    offsets: tuple[float, ...]
    kind: str = "piecewise"

    def u_in(self, r: int, s: float) -> float:
        return -(self.slopes[r] * s + self.offsets[r])

    def jump(self, b: int) -> bool:
        """Whether u is discontinuous at break b."""
        s = self.breaks[b]
        lo, hi = self.u_in(b, s), self.u_in(b + 1, s)
        return abs(lo - hi) > 1e-12 * max(abs(lo), abs(hi), 1e-300)


@dataclass(frozen=True, eq=False)
class CallableLaw:
    """u_inputs = func(t, y) with y the concatenated ``outputs`` (no sign applied)."""

    func: Callable
    outputs: tuple[str, ...]
    inputs: tuple[str, ...]


def proportional(output: str, gain: float, input: str) -> LinearLaw:
    """u = -gain * y_output (negative-feedback convention; see the module docstring)."""
    return LinearLaw(input, ((output, float(gain)),))


def derivative(output: str, gain: float, input: str) -> LinearLaw:
    """u = -gain * dy/dt, using the model's rate output (tip_displacement -> tip_velocity)."""
    return LinearLaw(input, ((rate_name(output), float(gain)),))


def pd(output: str, kp: float, kd: float, input: str) -> LinearLaw:
    """u = -(kp y + kd dy/dt) [input units per output unit, per output unit per s]."""
    return LinearLaw(input, ((output, float(kp)), (rate_name(output), float(kd))))


def lti(system, outputs, inputs) -> LTILaw:
    """Dynamic controller u = -K(s) y (python-control ``StateSpace`` or ``TransferFunction``)."""
    return LTILaw(system, _names(outputs), _names(inputs))


def bang_bang(output: str, amplitude: float, input: str) -> PiecewiseLaw:
    """u = -amplitude sgn(y), e.g. Plump's v = -Vc sgn(w_xt(L)) [V]."""
    a = float(amplitude)
    return PiecewiseLaw(input, ((output, 1.0),), (0.0,), (0.0, 0.0), (-a, a), "bang_bang")


def saturation(output: str, gain: float, limit: float, input: str) -> PiecewiseLaw:
    """u = -sat(gain y, limit): proportional feedback clipped to |u| <= limit."""
    L = float(limit)
    return PiecewiseLaw(input, ((output, float(gain)),), (-L, L), (0.0, 1.0, 0.0), (-L, 0.0, L), "saturation")


def dead_zone(output: str, gain: float, width: float, input: str) -> PiecewiseLaw:
    """u = -gain dz(y, width): zero for |y| < width, gain (|y| - width) sgn(y) outside."""
    g, w = float(gain), float(width)
    return PiecewiseLaw(input, ((output, 1.0),), (-w, w), (g, 0.0, g), (g * w, 0.0, -g * w), "dead_zone")


def callable_law(func: Callable, outputs, inputs) -> CallableLaw:
    """User law u = func(t, y): t [s], y the values of ``outputs`` (1-D array),
    returning one value per name in ``inputs``."""
    return CallableLaw(func, _names(outputs), _names(inputs))


def _names(x) -> tuple[str, ...]:
    return (x,) if isinstance(x, str) else tuple(x)


def _rows(plant: Plant, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, D, E) of the signal sum(weight * y)."""
    parts = [tuple(w * a[0] for a in plant.output(name)) for name, w in terms]
    return tuple(sum(p[i] for p in parts) for i in range(3))


# ----------------------------------------------------------------------------
# Excitation generator: harmonic and step inputs as states of a linear system
# ----------------------------------------------------------------------------
@dataclass
class _Generator:
    """g' = Ag g, excitation input u_e = W g; g[0] = 1 is the unit state (affine laws)."""

    Ag: np.ndarray
    W: np.ndarray
    g0: np.ndarray
    harmonics: list  # (index of the (cos, sin) pair, Harmonic)
    steps: list  # (index, Step)
    jumps: list  # (time, kind, data): ('g', index) sets g[index] = 1, ('impulse', (input, strength))
    x0: np.ndarray
    loop0: np.ndarray | None


def _generator(plant: Plant, items) -> _Generator:
    harmonics = [i for i in items if isinstance(i, Harmonic)]
    steps = [i for i in items if isinstance(i, Step)]
    ng = 1 + 2 * len(harmonics) + len(steps)
    Ag, W, g0 = np.zeros((ng, ng)), np.zeros((plant.n_inputs, ng)), np.zeros(ng)
    g0[0] = 1.0
    gen = _Generator(Ag, W, g0, [], [], [], np.zeros(plant.n_states), None)
    for k, h in enumerate(harmonics):
        i = 1 + 2 * k  # (cos, sin)(omega t + phase): c' = -omega s, s' = omega c
        Ag[i, i + 1], Ag[i + 1, i] = -h.frequency, h.frequency
        g0[i], g0[i + 1] = math.cos(h.phase), math.sin(h.phase)
        W[plant.input_index(h.input), i + 1] += h.amplitude
        gen.harmonics.append((i, h))
    for k, s in enumerate(steps):
        i = 1 + 2 * len(harmonics) + k
        W[plant.input_index(s.input), i] += s.amplitude
        g0[i] = 1.0 if s.time <= 0 else 0.0
        gen.steps.append((i, s))
        if s.time > 0:
            gen.jumps.append((s.time, "g", i))
    for imp in (i for i in items if isinstance(i, Impulse)):
        gen.jumps.append((max(imp.time, 0.0), "impulse", (plant.input_index(imp.input), imp.strength)))
    for ic in (i for i in items if isinstance(i, InitialState)):
        gen.x0 = gen.x0 + _checked_x0(plant, ic.x0)
        if ic.loop0 is not None:
            gen.loop0 = ic.loop0 if gen.loop0 is None else gen.loop0 + ic.loop0
    unknown = [i for i in items if not isinstance(i, (Harmonic, Step, Impulse, InitialState))]
    if unknown:
        raise SimulationError(f"loading: cannot use {unknown[0]!r} (harmonic, step, impulse or an initial state)")
    gen.jumps.sort(key=lambda j: j[0])
    return gen


def _checked_x0(plant: Plant, x0) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (plant.n_states,):
        raise SimulationError(f"initial state: shape {x0.shape}, expected ({plant.n_states},)")
    return x0


# ----------------------------------------------------------------------------
# Continuous closed loop: z = [x, xk (LTI controllers), us (input states), g]
# ----------------------------------------------------------------------------
class _Loop:
    """The closed loop as z' = F z with F = F0 + Bn Pn and u = (U0 + Un Pn) z,
    where Pn z are the nonlinear laws' inputs (0 for a linear loop)."""

    def __init__(self, plant: Plant, laws, gen: _Generator):
        self.plant, self.gen = plant, gen
        self.linear = [l for l in laws if isinstance(l, LinearLaw)]
        self.ltis = [l for l in laws if isinstance(l, LTILaw)]
        self.pw = [l for l in laws if isinstance(l, PiecewiseLaw)]
        self.calls = [l for l in laws if isinstance(l, CallableLaw)]
        self._measure()
        self._controllers()
        self._rate_inputs()
        self._sizes()
        self._assemble()
        self._nonlinear_rows()

    # -- pieces --------------------------------------------------------------
    def _measure(self):
        """Stacked outputs y of the linear laws and the static gain K (u = -K y - ...)."""
        p = self.plant
        names = []
        for law in self.linear:
            names += [n for n, _ in law.terms if n not in names]
        for law in self.ltis:
            names += [n for n in law.outputs if n not in names]
        self.y_names = names
        parts = [p.output(n) for n in names]
        ny, nu, nx = len(names), p.n_inputs, p.n_states
        self.Cy = np.vstack([c[0] for c in parts]) if parts else np.zeros((0, nx))
        self.Dy = np.vstack([c[1] for c in parts]) if parts else np.zeros((0, nu))
        self.Ey = np.vstack([c[2] for c in parts]) if parts else np.zeros((0, nu))
        self.K = np.zeros((nu, ny))
        for law in self.linear:
            for n, g in law.terms:
                self.K[p.input_index(law.input), names.index(n)] += g

    def _controllers(self):
        """Block-diagonal LTI controllers: xk' = Ak xk + Bk y, u = -Ck xk - Dk y."""
        blocks, nu = [], self.plant.n_inputs
        for law in self.ltis:
            import control  # only when a controller is given: the import costs about a second

            sys = control.ss(law.system)
            if sys.isdtime(strict=True):
                raise SimulationError("lti: a discrete-time controller needs sample_rate= equal to 1/dt")
            if sys.ninputs != len(law.outputs) or sys.noutputs != len(law.inputs):
                raise SimulationError(f"lti: system is {sys.noutputs}x{sys.ninputs}, laws name "
                                      f"{len(law.inputs)} inputs and {len(law.outputs)} outputs")  # fmt: skip
            iy = [self.y_names.index(n) for n in law.outputs]
            iu = [self.plant.input_index(n) for n in law.inputs]
            blocks.append((np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D), iy, iu))
            if np.any(self.Ey[iy] != 0):
                raise SimulationError("lti: the controller's outputs respond to the input's rate (E != 0); "
                                      "use a static law on them or set axial_inertia = true")  # fmt: skip
        nk = sum(b[0].shape[0] for b in blocks)
        ny = len(self.y_names)
        self.Ak, self.Bk, self.Ck = np.zeros((nk, nk)), np.zeros((nk, ny)), np.zeros((nu, nk))
        i = 0
        for Ak, Bk, Ck, Dk, iy, iu in blocks:
            n = Ak.shape[0]
            self.Ak[i : i + n, i : i + n] = Ak
            self.Bk[i : i + n][:, iy] = Bk
            self.Ck[np.ix_(iu, range(i, i + n))] += Ck
            self.K[np.ix_(iu, iy)] += Dk
            i += n

    def _rate_inputs(self):
        """Inputs that static feedback of an output with E != 0 turns into states."""
        KE = self.K @ self.Ey
        self.ci = np.flatnonzero(np.any(KE != 0, axis=1))
        if not self.ci.size:
            return
        others = np.setdiff1d(np.arange(self.plant.n_inputs), self.ci)
        fed = np.flatnonzero(np.any(self.K != 0, axis=1))
        Q = KE[np.ix_(self.ci, self.ci)]
        if (np.any(KE[:, others] != 0) or not set(fed) <= set(self.ci)
                or np.linalg.cond(Q) > 1e12 or self.ltis):  # fmt: skip
            raise SimulationError(
                "feedback of an output with E != 0 (it responds to the input's rate, e.g. u1_tip_rate to strain):"
                " handled exactly only when every linear law is on such an input and no LTI controller is used")
        shared = [self.plant.inputs[i] for i in self.ci
                  if np.any(self.gen.W[i] != 0) or any(self.plant.input_index(l.input) == i for l in self.pw)]
        shared += [n for l in self.calls for n in l.inputs if self.plant.input_index(n) in self.ci]
        shared += [self.plant.inputs[d[0]] for _, kind, d in self.gen.jumps if kind == "impulse" and d[0] in self.ci]
        if shared:
            raise SimulationError(f"input {shared[0]!r}: rate feedback makes it a state; it cannot also carry "
                                  "an excitation or another law")  # fmt: skip
        self.Qinv = np.linalg.inv(Q)

    def _sizes(self):
        p = self.plant
        self.nx, self.nk, self.nus, self.ng = p.n_states, self.Ak.shape[0], self.ci.size, self.gen.Ag.shape[0]
        o = np.cumsum([0, self.nx, self.nk, self.nus, self.ng])
        self.sx, self.sk, self.sus, self.sg = (slice(o[i], o[i + 1]) for i in range(4))
        self.nz = int(o[-1])
        self.one = self.sg.start  # index of the unit state
        S = lambda s: np.eye(self.nz)[s]
        self.Sx, self.Sk, self.Sus, self.Sg = S(self.sx), S(self.sk), S(self.sus), S(self.sg)

    def _assemble(self):
        p, nu = self.plant, self.plant.n_inputs
        Wz = self.gen.W @ self.Sg
        F0 = np.zeros((self.nz, self.nz))
        Bn = np.zeros((self.nz, nu))
        F0[self.sg] = self.gen.Ag @ self.Sg
        if self.nus:  # u_ci = us, a state:  us' = -Q^-1 (us + K Cy x + K Dy u)
            U0 = Wz.copy()
            U0[self.ci] += self.Sus
            Un = np.eye(nu)
            Kc = self.K[self.ci]
            F0[self.sus] = -self.Qinv @ (self.Sus + Kc @ self.Cy @ self.Sx + Kc @ self.Dy @ U0)
            Bn[self.sus] = -self.Qinv @ Kc @ self.Dy @ Un
        else:  # algebraic loop through D: (I + K Dy) u_lin = -K Cy x - Ck xk - K Dy u_exo
            Minv = np.linalg.inv(np.eye(nu) + self.K @ self.Dy)
            U0 = Minv @ (Wz - self.K @ self.Cy @ self.Sx - self.Ck @ self.Sk)
            Un = Minv
            F0[self.sk] = self.Ak @ self.Sk + self.Bk @ (self.Cy @ self.Sx + self.Dy @ U0)
            Bn[self.sk] = self.Bk @ self.Dy @ Un
        F0[self.sx] = p.A @ self.Sx + p.B @ U0
        Bn[self.sx] = p.B @ Un
        self.F0, self.Bn, self.U0, self.Un = F0, Bn, U0, Un

    def _signal_row(self, C, D, E, what):
        """Row over z of a measured signal that must not depend on the nonlinear laws' inputs."""
        through = (D @ self.Un)[self.nonlinear_inputs]
        if np.any(np.abs(through) > 1e-12 * np.abs(D).max(initial=1.0)) or np.any(E != 0):
            raise SimulationError(f"{what}: its signal has feedthrough from the controlled inputs (D or E != 0);"
                                  " choose another output or use a linear law")  # fmt: skip
        return C @ self.Sx + D @ self.U0

    def _nonlinear_rows(self):
        p = self.plant
        self.nonlinear_inputs = sorted({p.input_index(l.input) for l in self.pw}
                                       | {p.input_index(n) for l in self.calls for n in l.inputs})
        self.sigma = [self._signal_row(*_rows(p, l.terms), l.kind) for l in self.pw]
        self.pw_input = [p.input_index(l.input) for l in self.pw]
        if len(set(self.pw_input)) < len(self.pw_input):
            raise SimulationError("switching laws: at most one switching law per input")
        self.call_rows = [np.vstack([self._signal_row(*p.output(n), "callable law") for n in l.outputs])
                          for l in self.calls]  # fmt: skip

    # -- uses ----------------------------------------------------------------
    @property
    def linear_only(self) -> bool:
        return not (self.pw or self.calls)

    @property
    def core(self) -> slice:
        """The loop's own states [x, xk, us] (not the generator)."""
        return slice(0, self.sg.start)

    def initial(self) -> np.ndarray:
        z = np.zeros(self.nz)
        z[self.sx], z[self.sg] = self.gen.x0, self.gen.g0
        if self.gen.loop0 is not None:
            z[self.nx : self.sg.start] = self.gen.loop0
        return z

    def jump(self, z, kind, data) -> np.ndarray:
        z = z.copy()
        if kind == "g":
            z[self.sg.start + data] = 1.0
        else:  # impulse on input j: z jumps by the loop's response to a unit input impulse
            j, strength = data
            z += self.Bn[:, j] * strength
        return z

    def eigenvalues(self) -> np.ndarray:
        c = self.core
        return np.linalg.eigvals(self.F0[c, c])


def closed_loop_matrix(plant: Plant, laws) -> np.ndarray:
    """State matrix of a linear closed loop on [x, controller states, input states] [1/s]."""
    loop = _Loop(plant, _as_laws(laws), _generator(plant, ()))
    if not loop.linear_only:
        raise SimulationError("closed_loop_matrix: only linear laws have one")
    c = loop.core
    return loop.F0[c, c]


def closed_loop_eigenvalues(plant: Plant, laws) -> np.ndarray:
    """Eigenvalues of a linear closed loop [1/s]."""
    return np.linalg.eigvals(closed_loop_matrix(plant, laws))


def _as_laws(laws) -> tuple:
    if laws is None:
        return ()
    if isinstance(laws, (LinearLaw, LTILaw, PiecewiseLaw, CallableLaw)):
        return (laws,)
    laws = tuple(laws)
    bad = [l for l in laws if not isinstance(l, (LinearLaw, LTILaw, PiecewiseLaw, CallableLaw))]
    if bad:
        raise SimulationError(f"laws: {bad[0]!r} is not a feedback law (use proportional, pd, lti, bang_bang, ...)")
    return laws


# ----------------------------------------------------------------------------
# Switching modes of the piecewise laws (exact path)
# ----------------------------------------------------------------------------
@dataclass
class _Mode:
    F: np.ndarray
    U: np.ndarray
    P: np.ndarray
    rows: np.ndarray  # event functions e: an event when e z crosses 0 upwards
    meta: list  # (law index, kind) per row
    phi: np.ndarray | None = None  # expm(F h_sub) for the output step
    nsub: int = 1


class _Switching:
    """Modes (region or sliding state of each piecewise law) and their transitions."""

    def __init__(self, loop: _Loop):
        self.loop = loop
        self.cache: dict = {}

    def mode(self, key) -> _Mode:
        if key not in self.cache:
            self.cache[key] = self._build(key)
        return self.cache[key]

    def _build(self, key) -> _Mode:
        lp = self.loop
        P = np.zeros((lp.plant.n_inputs, lp.nz))
        sliding = []
        for j, (law, st) in enumerate(zip(lp.pw, key)):
            if isinstance(st, tuple):
                sliding.append(j)
                continue
            P[lp.pw_input[j]] -= law.slopes[st] * lp.sigma[j]
            P[lp.pw_input[j], lp.one] -= law.offsets[st]
        if sliding:  # Filippov: equivalent inputs that keep s_j' = 0 on the surface
            Ffix = lp.F0 + lp.Bn @ P
            G = np.array([[lp.sigma[j] @ lp.Bn[:, lp.pw_input[l]] for l in sliding] for j in sliding])
            if np.linalg.cond(G) > 1e12:
                raise _Stop("zeno", "sign law chatters on a surface of relative degree > 1 (no sliding mode)")
            R = -np.linalg.solve(G, np.array([lp.sigma[j] @ Ffix for j in sliding]))
            for r, l in zip(R, sliding):
                P[lp.pw_input[l]] += r
        rows, meta = self._events(key, P)
        return _Mode(lp.F0 + lp.Bn @ P, lp.U0 + lp.Un @ P, P, rows, meta)

    def _events(self, key, P):
        lp, rows, meta = self.loop, [], []
        e1 = np.eye(lp.nz)[lp.one]
        for j, (law, st) in enumerate(zip(lp.pw, key)):
            if isinstance(st, tuple):  # leave the surface when u_eq reaches a side's value
                b = st[1]
                lo, hi = sorted((law.u_in(b, law.breaks[b]), law.u_in(b + 1, law.breaks[b])))
                rho = P[lp.pw_input[j]]
                rows += [rho - hi * e1, lo * e1 - rho]
                meta += [(j, "hi"), (j, "lo")]
                continue
            if st < len(law.breaks):
                rows.append(lp.sigma[j] - law.breaks[st] * e1)
                meta.append((j, "up"))
            if st > 0:
                rows.append(law.breaks[st - 1] * e1 - lp.sigma[j])
                meta.append((j, "down"))
        return np.array(rows).reshape(-1, lp.nz), meta

    def sdot(self, key, j, z) -> float:
        return self.loop.sigma[j] @ (self.mode(key).F @ z)

    def classify(self, z) -> tuple:
        """Mode of the state z; on a switching surface, decided by the flow."""
        lp = self.loop
        key = [int(np.searchsorted(l.breaks, s @ z)) for l, s in zip(lp.pw, lp.sigma)]
        for j, law in enumerate(lp.pw):
            s = lp.sigma[j] @ z
            tol = 1e-12 * (np.abs(lp.sigma[j]) @ np.abs(z)) + 1e-300
            near = [b for b in range(len(law.breaks)) if abs(s - law.breaks[b]) <= tol and law.jump(b)]
            if near:
                key[j] = self._at_surface(tuple(key), j, near[0], z, s >= law.breaks[near[0]])
        return tuple(key)

    def _at_surface(self, key, j, b, z, above: bool):
        below_rate = self.sdot(_with(key, j, b), j, z)
        above_rate = self.sdot(_with(key, j, b + 1), j, z)
        if below_rate > 0 and above_rate < 0:
            return ("s", b)
        if above_rate >= 0 and below_rate >= 0:
            return b + 1
        if above_rate <= 0 and below_rate <= 0:
            return b
        return b + 1 if above else b

    def transition(self, key, j, kind, z) -> tuple:
        law, st = self.loop.pw[j], key[j]
        if kind in ("hi", "lo"):
            b = st[1]
            below_is_hi = law.u_in(b, law.breaks[b]) > law.u_in(b + 1, law.breaks[b])
            return _with(key, j, b if below_is_hi == (kind == "hi") else b + 1)
        new, b = (st + 1, st) if kind == "up" else (st - 1, st - 1)
        if law.jump(b):
            rate = self.sdot(_with(key, j, new), j, z)
            if (kind == "up" and rate < 0) or (kind == "down" and rate > 0):
                return _with(key, j, ("s", b))
        return _with(key, j, new)


def _with(key, j, value):
    key = list(key)
    key[j] = value
    return tuple(key)


class _Stop(Exception):
    def __init__(self, status, message):
        super().__init__(message)
        self.status, self.message = status, message


# ----------------------------------------------------------------------------
# Growth monitor
# ----------------------------------------------------------------------------
class _Monitor:
    """Stops a run when V(t) > limit^2 max(V(s), s <= t/2), V the plant energy norm."""

    def __init__(self, W, limit, n):
        self.W, self.limit2 = W, float(limit) ** 2
        self.V, self.vmax = np.zeros(n), np.zeros(n)

    def check(self, k, x) -> bool:
        v = float(x @ self.W @ x)  # callers silence overflow warnings: the guard below handles them
        if not math.isfinite(v) or v > 1e250:  # a hard guard for growth faster than the ratio test sees
            self.V[k] = v if math.isfinite(v) else 1e250
            return True
        self.V[k] = v
        self.vmax[k] = max(v, self.vmax[k - 1]) if k else v
        ref = self.vmax[k // 2]
        return k >= 20 and ref > 0 and v > self.limit2 * ref

    def threshold(self, k) -> float:
        """An energy the run must not pass before sample k + 1 is checked (a safety net
        for integrators between checks; the sample test above is the stricter one)."""
        return self.limit2 * self.vmax[k] if self.vmax[k] > 0 else math.inf


def _growth_rate(t: np.ndarray, V: np.ndarray) -> float:
    """Exponential growth rate [1/s] of sqrt(V) over the second half of the run,
    fitted to its local peaks (the energy of an oscillating mode ripples)."""
    keep = (t >= t[-1] / 2) & (V > 0)
    tt, S = t[keep], 0.5 * np.log(V[keep])
    if tt.size < 3:
        return float("nan")
    peaks = np.flatnonzero((S[1:-1] > S[:-2]) & (S[1:-1] >= S[2:])) + 1
    if peaks.size >= 4:
        tt, S = tt[peaks], S[peaks]
    return float(np.polyfit(tt, S, 1)[0])


# ----------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------
@dataclass(eq=False)
class SimulationResult:
    """A simulated run.

    Attributes
    ----------
    t : ndarray
        Sample times [s].
    states : ndarray, (nt, n)
        Plant states x.
    outputs : dict of str -> ndarray
        Every plant output at the samples (units of :class:`Plant`); multi-row
        outputs are (nt, rows).
    inputs : ndarray, (nt, m)
        Plant inputs u (excitation plus control), columns ``input_names``.
    input_names : tuple of str
    energies : dict of str -> ndarray
        T, U1, U2, U3 [J], R [W/2], V = T + U [J] at the samples.
    loop_states : ndarray
        LTI controller states and input states of rate feedback.
    stable : bool
        False when the run grew beyond the limit, or a linear loop has an
        eigenvalue with positive real part.
    status : str
        ``"completed"``, ``"unstable"``, ``"zeno"`` or ``"failed"``.
    message : str
    stopped_at : float or None
        Time [s] at which an unstable run was stopped.
    amplitude : float
        max |tip displacement| [m] over the run (nan if the plant has none).
    growth_rate : float or None
        Estimated exponential growth rate of the energy norm [1/s] (unstable runs).
    eigen_growth_rate : float or None
        max Re(eigenvalue) of a linear closed loop [1/s].
    method : str
    switch_times : ndarray
        Times [s] of switches of piecewise laws (exact path).
    switch_states : ndarray
        Plant states at those switches.
    """

    t: np.ndarray
    states: np.ndarray
    outputs: dict
    inputs: np.ndarray
    input_names: tuple
    energies: dict
    loop_states: np.ndarray
    stable: bool
    status: str
    message: str
    stopped_at: float | None
    amplitude: float
    growth_rate: float | None
    eigen_growth_rate: float | None
    method: str
    switch_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    switch_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def input(self, name: str) -> np.ndarray:
        """One input's history."""
        return self.inputs[:, self.input_names.index(name)]

    def plot(self, ax=None, outputs=("tip_displacement",)):
        """Plot outputs against time on ``ax`` (a new figure if None); returns ax."""
        if ax is None:
            import matplotlib.pyplot as plt

            _, ax = plt.subplots()
        for name in _names(outputs):
            ax.plot(self.t, self.outputs[name], label=name)
        if self.stopped_at is not None:
            ax.axvline(self.stopped_at, color="k", ls=":", label=f"stopped ({self.status})")
        ax.set_xlabel("t [s]")
        ax.legend(loc="best")
        return ax


def window_max(result: SimulationResult, output: str = "tip_displacement", window=None) -> float:
    """max |y| over the samples with t in ``window`` = (t0, t1) [s] (all rows of a
    multi-row output, e.g. ``w_profile`` for max over x of |w|)."""
    y = np.abs(result.outputs[output][_window(result.t, window)])
    return float(y.max()) if y.size else float("nan")


def period_amplitudes(result: SimulationResult, output: str, period: float, window=None):
    """max |y| in each whole period [s] inside ``window``; returns (start times, maxima)."""
    t = result.t
    t0, t1 = (t[0], t[-1]) if window is None else window
    n = math.floor((t1 - t0) / period + 1e-9)
    starts = t0 + period * np.arange(n)
    y = np.abs(result.outputs[output])
    amps = [y[(t >= s) & (t < s + period)].max() for s in starts]
    return starts, np.array(amps)


def fitted_amplitude(result: SimulationResult, output: str, frequency: float, window=None) -> float:
    """Amplitude of the least-squares fit y = a0 + a cos(wt) + b sin(wt) over ``window``."""
    sel = _window(result.t, window)
    t, y = result.t[sel], np.asarray(result.outputs[output])[sel]
    X = np.column_stack([np.ones_like(t), np.cos(frequency * t), np.sin(frequency * t)])
    coef = np.linalg.lstsq(X, y, rcond=None)[0]
    return float(np.hypot(coef[1], coef[2]))


def _window(t, window):
    if window is None:
        return np.ones(t.shape, dtype=bool)
    return (t >= window[0] - 1e-12) & (t <= window[1] + 1e-12)


# ----------------------------------------------------------------------------
# Steady state of a harmonically forced linear loop (frequency response)
# ----------------------------------------------------------------------------
@dataclass(eq=False)
class SteadyState:
    """Periodic response y(t) = offset + Im(phasor exp(i omega t)) of a linear loop.

    Attributes
    ----------
    frequency : float
        omega [rad/s] (0 for steps only).
    phasors : dict of str -> complex ndarray
        Complex amplitude of every output (convention of ``harmonic``: sin).
    offsets : dict of str -> ndarray
        Static part (steps).
    amplitudes : dict of str -> float or ndarray
        |phasor| [output units].
    loop_phasor, loop_offset : ndarray
        The same for the loop states [x, controller states, input states].
    """

    frequency: float
    phasors: dict
    offsets: dict
    amplitudes: dict
    loop_phasor: np.ndarray
    loop_offset: np.ndarray
    n_states: int

    def state_at(self, t: float) -> np.ndarray:
        return self.loop_offset + np.imag(self.loop_phasor * np.exp(1j * self.frequency * t))

    def initial_condition(self, t: float = 0.0) -> InitialState:
        """The state on the periodic orbit at time t [s], as an initial state."""
        z = self.state_at(t)
        return InitialState(z[: self.n_states], z[self.n_states :] if z.size > self.n_states else None)

    def evaluate(self, output: str, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        ph = np.squeeze(self.phasors[output])
        return np.squeeze(self.offsets[output]) + np.imag(np.multiply.outer(np.exp(1j * self.frequency * t), ph))


def steady_state(plant: Plant, laws=(), loading=None) -> SteadyState:
    """Steady-state response of a linear closed loop to harmonic loads at one
    frequency (and steps), by the frequency response (iw I - F)^-1.

    Impulses and initial conditions (transients) are ignored.
    """
    laws, items = _as_laws(laws), _items(loading)
    gen = _generator(plant, [i for i in items if isinstance(i, (Harmonic, Step))])
    loop = _Loop(plant, laws, gen)
    if not loop.linear_only:
        raise SimulationError("steady_state: only linear loops have a frequency response")
    omegas = {h.frequency for _, h in gen.harmonics}
    if len(omegas) > 1:
        raise SimulationError(f"steady_state: one harmonic frequency at a time, got {sorted(omegas)} rad/s")
    w = omegas.pop() if omegas else 0.0
    c, g = loop.core, loop.sg
    Fcc, Fcg = loop.F0[c, c], loop.F0[c, g]
    gconst, gph = np.zeros(loop.ng), np.zeros(loop.ng, dtype=complex)
    gconst[0] = 1.0
    for i, _ in gen.steps:
        gconst[i] = 1.0
    for i, h in gen.harmonics:  # cos -> i e^{i phi}, sin -> e^{i phi} in the Im convention
        gph[i], gph[i + 1] = 1j * np.exp(1j * h.phase), np.exp(1j * h.phase)
    zc0 = -np.linalg.solve(Fcc, Fcg @ gconst)
    zph = np.linalg.solve(1j * w * np.eye(Fcc.shape[0]) - Fcc, Fcg @ gph) if w > 0 else np.zeros_like(zc0, complex)
    full0, fullph = np.concatenate([zc0, gconst]), np.concatenate([zph, gph])
    u0, uph = loop.U0 @ full0, loop.U0 @ fullph
    phasors, offsets = {}, {}
    for name, (C, D, E) in plant.output_maps.items():
        phasors[name] = C @ zph[loop.sx] + D @ uph + 1j * w * (E @ uph)
        offsets[name] = C @ zc0[loop.sx] + D @ u0
    amps = {k: (float(abs(v[0])) if v.size == 1 else np.abs(v)) for k, v in phasors.items()}
    return SteadyState(w, phasors, offsets, amps, zph, zc0, plant.n_states)


# ----------------------------------------------------------------------------
# Runners
# ----------------------------------------------------------------------------
@dataclass
class _Run:
    t: np.ndarray
    x: np.ndarray
    loop: np.ndarray
    u: np.ndarray
    du: np.ndarray
    V: np.ndarray
    status: str = "completed"
    message: str = ""
    stopped_at: float | None = None
    events: list = field(default_factory=list)
    tV: np.ndarray | None = None  # times of V when they differ from t (sampled runs)


def _grid(t_end, dt):
    if not (dt > 0 and t_end > 0):
        raise SimulationError(f"t_end and dt: must be > 0 s, got {t_end!r}, {dt!r}")
    n = int(round(t_end / dt))
    return np.arange(n + 1) * dt


class _Exact:
    """Exact-discretisation runner with event location for switching laws."""

    def __init__(self, loop: _Loop, t, growth_limit, max_events):
        self.loop, self.t, self.dt = loop, t, t[1] - t[0]
        self.sw = _Switching(loop)
        self.monitor = _Monitor(loop.plant.energy_weight(), growth_limit, t.size)
        self.max_events, self.events = max_events, []

    def step_matrix(self, md: _Mode, h: float):
        """expm(F h) as (matrix, substeps): substeps keep the growth per product below 10x."""
        c = self.loop.core
        sigma = max(np.linalg.eigvals(md.F[c, c]).real.max(initial=0.0), 0.0)
        nsub = max(1, math.ceil(sigma * h / math.log(10.0)))
        return sla.expm(md.F * (h / nsub)), nsub

    def propagate(self, md, z, h):
        if h == self.dt:
            if md.phi is None:
                md.phi, md.nsub = self.step_matrix(md, h)
            phi, nsub = md.phi, md.nsub
        else:
            phi, nsub = self.step_matrix(md, h)
        for _ in range(nsub):
            z = phi @ z
        return z

    def run(self) -> _Run:
        lp, t = self.loop, self.t
        Z, keys = np.zeros((t.size, lp.nz)), [None] * t.size
        z = lp.initial()
        jumps = list(lp.gen.jumps)
        z, jumps = self._apply_jumps(z, jumps, 0.0)
        status, msg, stop = "completed", "", None
        try:
            key = self.sw.classify(z) if lp.pw else ()
        except _Stop as s:
            return self._record(Z[:0], [], s.status, s.message, 0.0)
        for k in range(t.size):
            if k:
                try:
                    z, key, jumps = self._advance_to(z, key, t[k - 1], t[k], jumps)
                except _Stop as s:
                    status, msg, stop = s.status, s.message, t[k - 1]
                    break
            Z[k], keys[k] = z, key
            if self.monitor.check(k, z[lp.sx]):
                status, stop = "unstable", t[k]
                msg = f"energy norm grew by more than {math.sqrt(self.monitor.limit2):g}x; stopped at t = {t[k]:.6g} s"
                k += 1
                break
        else:
            k = t.size
        return self._record(Z[:k], keys[:k], status, msg, stop)

    def _apply_jumps(self, z, jumps, t_now):
        while jumps and jumps[0][0] <= t_now:
            _, kind, data = jumps.pop(0)
            z = self.loop.jump(z, kind, data)
        return z, jumps

    def _advance_to(self, z, key, t0, t1, jumps):
        while jumps and jumps[0][0] <= t1:
            tj = jumps[0][0]
            z, key = self._segment(z, key, t0, tj)
            z, jumps = self._apply_jumps(z, jumps, tj)
            key, t0 = (self.sw.classify(z) if self.loop.pw else ()), tj
        if t1 > t0:
            z, key = self._segment(z, key, t0, t1)
        return z, key, jumps

    def _segment(self, z, key, t0, t1):
        """Advance from t0 to t1 [s], switching modes at located events."""
        count = 0
        while t1 - t0 > 0:
            md = self.sw.mode(key)
            # grid times k dt carry round-off growing with k: a step within 1e-7 dt of dt is the step dt
            h = self.dt if abs((t1 - t0) - self.dt) <= 1e-7 * self.dt else t1 - t0
            z1 = self.propagate(md, z, h)
            hit = self._first_event(md, z, z1, h) if md.rows.size else None
            if hit is None:
                return z1, key
            tau, r = hit
            z = sla.expm(md.F * tau) @ z
            j, kind = md.meta[r]
            key = self.sw.transition(key, j, kind, z)
            t0 += tau
            self.events.append((t0, z[self.loop.sx].copy(), j, kind, key))
            count += 1
            if count > self.max_events:
                raise _Stop("zeno", f"more than {self.max_events} switches in one step at t = {t0:.6g} s")
        return z, key

    def _first_event(self, md, z, z1, h):
        """(time, row) of the first event in (0, h], located on the exact flow."""
        v0, v1 = np.minimum(md.rows @ z, 0.0), md.rows @ z1
        d0, d1 = md.rows @ (md.F @ z), md.rows @ (md.F @ z1)
        # A crossing must exceed round-off in the terms of e z: a state left on a
        # surface (after a switch, or drifting in a sliding mode) must not re-trigger.
        noise = 1e-12 * (np.abs(md.rows) @ np.abs(z1))
        best = None
        for r in range(v0.size):
            end, vend = h, v1[r]
            if vend <= noise[r] and d0[r] > 0 and d1[r] < 0:  # a hump inside the step may cross 0
                tm = _hermite_peak(v0[r], v1[r], d0[r] * h, d1[r] * h) * h
                vm = md.rows[r] @ (sla.expm(md.F * tm) @ z)
                end, vend = (tm, vm) if vm > noise[r] else (h, vend)
            if vend <= noise[r]:
                continue
            f = lambda s, r=r: (md.rows[r] @ (sla.expm(md.F * s) @ z)) if s > 0 else min(v0[r], -1e-300)
            if f(end) <= 0:  # the crossing was round-off in the stepped product
                continue
            tau = _past_root(f, end, h)
            if best is None or tau < best[0]:
                best = (tau, r)
        return best

    def _record(self, Z, keys, status, msg, stop) -> _Run:
        lp = self.loop
        u, du = np.zeros((Z.shape[0], lp.plant.n_inputs)), np.zeros((Z.shape[0], lp.plant.n_inputs))
        for key in set(keys):
            sel = np.array([k == key for k in keys])
            md = self.sw.mode(key)
            u[sel], du[sel] = Z[sel] @ md.U.T, Z[sel] @ (md.U @ md.F).T
        run = _Run(self.t[: Z.shape[0]], Z[:, lp.sx], Z[:, lp.nx : lp.sg.start], u, du,
                   self.monitor.V[: Z.shape[0]], status, msg, stop, self.events)  # fmt: skip
        return run


def _past_root(f, end: float, h: float) -> float:
    """First root of f in (0, end], nudged to where f > 0: the state after the
    switch then lies strictly on the new side, so a tangential exit from a
    sliding mode cannot ping-pong between modes at one instant."""
    tau = brentq(f, 0.0, end, xtol=1e-15 * h, rtol=4 * np.finfo(float).eps)
    step = 1e-15 * h
    while f(tau) <= 0 and tau < end:
        tau = min(end, tau + step)
        step *= 4
    return tau


def _hermite_peak(v0, v1, m0, m1) -> float:
    """Argmax in [0, 1] of the cubic Hermite interpolant with values v0, v1 and slopes m0, m1."""
    a = 6 * v0 + 3 * m0 - 6 * v1 + 3 * m1  # p'(s) = a s^2 + b s + c
    b = -6 * v0 - 4 * m0 + 6 * v1 - 2 * m1
    c = m0
    roots = np.roots([a, b, c]) if abs(a) > 1e-300 else np.array([-c / b])
    cand = [r.real for r in np.atleast_1d(roots) if abs(r.imag) < 1e-12 and 0 < r.real < 1]
    if not cand:
        return 0.5

    def p(s):
        return ((2 * s**3 - 3 * s**2 + 1) * v0 + (s**3 - 2 * s**2 + s) * m0
                + (3 - 2 * s) * s**2 * v1 + (s - 1) * s**2 * m1)  # fmt: skip

    return max(cand, key=p)


class _Ivp:
    """solve_ivp runner: z' = F0 z + Bn u_n(t, z), u_n from piecewise laws and callables."""

    def __init__(self, loop: _Loop, t, growth_limit, method, rtol, atol):
        self.loop, self.t = loop, t
        self.monitor = _Monitor(loop.plant.energy_weight(), growth_limit, t.size)
        self.method, self.rtol, self.atol = method, rtol, atol

    def u_n(self, t, z) -> np.ndarray:
        lp = self.loop
        u = np.zeros(lp.plant.n_inputs)
        for j, law in enumerate(lp.pw):
            s = lp.sigma[j] @ z
            u[lp.pw_input[j]] += law.u_in(bisect.bisect_left(law.breaks, s), s)
        for law, rows in zip(lp.calls, lp.call_rows):
            val = np.atleast_1d(np.asarray(law.func(t, rows @ z), dtype=float))
            for name, v in zip(law.inputs, val):
                u[lp.plant.input_index(name)] += v
        return u

    def rhs(self, t, z):
        lp = self.loop
        return lp.F0 @ z + lp.Bn @ self.u_n(t, z) if not lp.linear_only else lp.F0 @ z

    def jac(self, t, z):
        """F0 + Bn du_n/dz; a callable's du/dy by central differences in y (a few
        outputs, well scaled) rather than solve_ivp's differences in z, whose
        components span 15 orders of magnitude."""
        lp = self.loop
        J = lp.F0.copy()
        for j, law in enumerate(lp.pw):
            s = lp.sigma[j] @ z
            J -= np.outer(lp.Bn[:, lp.pw_input[j]], law.slopes[bisect.bisect_left(law.breaks, s)] * lp.sigma[j])
        for law, rows in zip(lp.calls, lp.call_rows):
            y = rows @ z
            cols = [lp.plant.input_index(n) for n in law.inputs]
            dudy = np.zeros((len(cols), y.size))
            for i in range(y.size):
                h = 1e-7 * (abs(y[i]) + 1e-9)
                yp, ym = y.copy(), y.copy()
                yp[i] += h
                ym[i] -= h
                dudy[:, i] = (np.atleast_1d(law.func(t, yp)) - np.atleast_1d(law.func(t, ym))) / (2 * h)
            J += lp.Bn[:, cols] @ dudy @ rows
        return J

    def run(self) -> _Run:
        lp, t = self.loop, self.t
        Z = np.zeros((t.size, lp.nz))
        jumps = list(lp.gen.jumps)
        z, jumps = self._jumps(lp.initial(), jumps, 0.0)
        Z[0], t_now, k = z, 0.0, 1
        self.monitor.check(0, z[lp.sx])
        chunk = max(16, t.size // 16)  # growth is checked between chunks
        while k < t.size:
            t_seg = min(t[min(k + chunk, t.size) - 1], jumps[0][0] if jumps else math.inf)
            idx = np.arange(k, t.size)[t[k:] <= t_seg * (1 + 1e-14)]
            z, n, stop = self._chunk(z, t_now, t_seg, idx, Z)
            for i in idx[:n]:
                if self.monitor.check(i, Z[i, lp.sx]):
                    stop = ("unstable", t[i], i + 1)
                    break
            if stop:
                return self._record(Z[: stop[2]], *self._stop_message(stop))
            t_now, k = t_seg, k + n
            z, jumps = self._jumps(z, jumps, t_now)
            if n and abs(t[k - 1] - t_now) <= 1e-14 * t[-1]:
                Z[k - 1] = z  # samples at a jump time hold the state after it, as on the exact path
        return self._record(Z, "completed", "", None)

    def _stop_message(self, stop):
        status, t_stop, _ = stop
        if status == "unstable":
            lim = math.sqrt(self.monitor.limit2)
            return status, f"energy norm grew by more than {lim:g}x; stopped at t = {t_stop:.6g} s", t_stop
        return status, stop[3], t_stop

    def _jumps(self, z, jumps, t_now):
        while jumps and jumps[0][0] <= t_now * (1 + 1e-14):
            _, kind, data = jumps.pop(0)
            z = self.loop.jump(z, kind, data)
        return z, jumps

    def _chunk(self, z, t0, t1, idx, Z):
        """Integrate from t0 to t1 [s], filling the samples idx; returns (z(t1), samples filled, stop)."""
        lp, W = self.loop, self.loop.plant.energy_weight()
        thr = self.monitor.threshold(idx[0] - 1) if idx.size else math.inf
        ev = lambda _t, zz: (zz[lp.sx] @ W @ zz[lp.sx]) - thr
        ev.terminal = True
        kw = {}
        if self.method in ("Radau", "BDF", "LSODA"):
            kw["jac"] = lp.F0 if lp.linear_only else self.jac
        t_eval = np.append(self.t[idx], t1) if not idx.size or self.t[idx[-1]] < t1 else self.t[idx]
        sol = solve_ivp(self.rhs, (t0, t1), z, method=self.method, t_eval=t_eval, rtol=self.rtol, atol=self.atol,
                        events=ev if math.isfinite(thr) else None, **kw)  # fmt: skip
        n = min(sol.t.size, idx.size)
        Z[idx[:n]] = sol.y.T[:n]
        if sol.status == -1:
            return z, n, ("failed", sol.t[-1] if sol.t.size else t0, idx[0] + n if idx.size else self.t.size,
                          f"solve_ivp failed: {sol.message}")  # fmt: skip
        if sol.status == 1:
            te = float(sol.t_events[0][0])
            return z, n, ("unstable", te, (idx[0] if idx.size else 0) + n)
        return sol.y[:, -1], n, None

    def _record(self, Z, status, msg, stop) -> _Run:
        lp = self.loop
        msg = msg or ""
        un = np.array([self.u_n(ti, zi) for ti, zi in zip(self.t, Z)]).reshape(Z.shape[0], -1)
        u = Z @ lp.U0.T + un @ lp.Un.T
        du = (Z @ lp.F0.T + un @ lp.Bn.T) @ lp.U0.T  # the rate of the nonlinear inputs is not included
        return _Run(self.t[: Z.shape[0]], Z[:, lp.sx], Z[:, lp.nx : lp.sg.start], u, du,
                    self.monitor.V[: Z.shape[0]], status, msg, stop)  # fmt: skip


class _Sampled:
    """Sampled-data loop with a zero-order hold: the plant and the excitation
    generator [x, g] advance exactly over each hold interval."""

    def __init__(self, plant: Plant, laws, gen: _Generator, t, rate, growth_limit):
        self.plant, self.gen, self.laws = plant, gen, laws
        self.Ts = 1.0 / float(rate)
        m = (t[1] - t[0]) / self.Ts
        if abs(m - round(m)) > 1e-9 * max(m, 1) or round(m) < 1:
            raise SimulationError(f"dt: must be a whole multiple of 1/sample_rate = {self.Ts:g} s, got {t[1] - t[0]:g}")
        self.every, self.t = int(round(m)), t
        self.nx, self.ng = plant.n_states, gen.Ag.shape[0]
        self.Fp = np.block([[plant.A, plant.B @ gen.W], [np.zeros((self.ng, self.nx)), gen.Ag]])
        self.Bp = np.vstack([plant.B, np.zeros((self.ng, plant.n_inputs))])
        self.phi, self.gam = self._zoh(self.Ts)
        # checked at every sample, not only the recorded ones: a sampled loop can diverge within dt
        self.monitor = _Monitor(plant.energy_weight(), growth_limit, (t.size - 1) * self.every + 1)
        self._controllers()

    def _zoh(self, h):
        n, m = self.Fp.shape[0], self.Bp.shape[1]
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = self.Fp * h, self.Bp * h
        E = sla.expm(big)
        return E[:n, :n], E[:n, n:]

    def _controllers(self):
        """One stacked measurement y_m = Cm x + Dm u for every law, and per law the
        rows of y_m it reads: a sample then costs a few small matrix products."""
        p, rows, self.ctrl = self.plant, [], []
        for law in self.laws:
            if isinstance(law, (LinearLaw, PiecewiseLaw)):
                sig = [_rows(p, ((n, g),)) for n, g in law.terms]
                if isinstance(law, PiecewiseLaw):
                    sig = [tuple(sum(c[i] for c in sig) for i in range(3))]
                entry = [law, [p.input_index(law.input)], None]
            else:
                sig = [tuple(a[0] for a in p.output(n)) for n in law.outputs]
                sys = self._discrete(law) if isinstance(law, LTILaw) else None
                entry = [law, [p.input_index(n) for n in law.inputs], sys]
            if any(np.any(c[2] != 0) for c in sig):
                raise SimulationError("sampled: an output with E != 0 (input-rate response) cannot be sampled")
            entry.append(np.arange(len(rows), len(rows) + len(sig)))
            rows += sig
            self.ctrl.append(entry)
        self.Cm = np.array([r[0] for r in rows]).reshape(-1, self.nx)
        self.Dm = np.array([r[1] for r in rows]).reshape(-1, p.n_inputs)

    def _discrete(self, law):
        import control

        sys = control.ss(law.system)
        if not sys.isdtime(strict=True):
            sys = control.sample_system(sys, self.Ts, method="zoh")
        if abs(sys.dt - self.Ts) > 1e-12 * self.Ts:
            raise SimulationError(f"lti: controller dt = {sys.dt:g} s differs from 1/sample_rate = {self.Ts:g} s")
        return tuple(np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))

    def control(self, tk, x, u_prev, xk):
        """Inputs computed at a sampling instant from y(t_k-) (held input u_prev)."""
        ym = self.Cm @ x + self.Dm @ u_prev
        uc = np.zeros(self.plant.n_inputs)
        for i, (law, iu, sys, idx) in enumerate(self.ctrl):
            if isinstance(law, LinearLaw):
                uc[iu[0]] -= sum(ym[idx])  # gains are folded into the rows
            elif isinstance(law, PiecewiseLaw):
                s = ym[idx[0]]
                uc[iu[0]] += law.u_in(bisect.bisect_left(law.breaks, s), s)
            elif sys is not None:
                Ad, Bd, Cd, Dd = sys
                uc[iu] -= Cd @ xk[i] + Dd @ ym[idx]
                xk[i] = Ad @ xk[i] + Bd @ ym[idx]
            else:
                uc[iu] += np.atleast_1d(np.asarray(law.func(tk, ym[idx]), dtype=float))
        return uc

    def run(self) -> _Run:
        p, t, nx = self.plant, self.t, self.nx
        zp = np.concatenate([self.gen.x0, self.gen.g0])
        xk = [np.zeros(e[2][0].shape[0]) if e[2] is not None else None for e in self.ctrl]
        jumps = list(self.gen.jumps)
        zp, jumps = self._jumps(zp, jumps, 0.0)
        X, U, DU = np.zeros((t.size, nx)), np.zeros((t.size, p.n_inputs)), np.zeros((t.size, p.n_inputs))
        uc = np.zeros(p.n_inputs)
        status, msg, stop, k = "completed", "", None, 0
        n_samples = (t.size - 1) * self.every
        for i in range(n_samples + 1):
            ue = self.gen.W @ zp[nx:]
            uc = self.control(i * self.Ts, zp[:nx], uc + ue, xk)
            grew = self.monitor.check(i, zp[:nx])
            if i % self.every == 0 or grew:
                k = math.ceil(i / self.every)  # an unstable stop is recorded at the next output sample
                X[k], U[k], DU[k] = zp[:nx], uc + ue, self.gen.W @ (self.gen.Ag @ zp[nx:])
            if grew:
                status, stop = "unstable", i * self.Ts
                msg = f"energy norm grew by more than {math.sqrt(self.monitor.limit2):g}x; stopped at t = {stop:.6g} s"
                break
            if i == n_samples:
                break
            zp, jumps = self._hold(zp, uc, i * self.Ts, jumps)
        k += 1
        tt = t[:k].copy()
        if stop is not None:
            tt[-1] = stop
        run = _Run(tt, X[:k], np.zeros((k, 0)), U[:k], DU[:k], self.monitor.V[: i + 1], status, msg, stop)
        run.tV = np.arange(i + 1) * self.Ts
        return run

    def _hold(self, zp, uc, t0, jumps):
        """Advance one hold interval from t0 [s], applying scheduled jumps inside it."""
        done = 0.0  # time elapsed in this interval
        while jumps and jumps[0][0] < t0 + self.Ts * (1 - 1e-9):
            tau = jumps[0][0] - t0 - done
            phi, gam = self._zoh(tau)
            zp = phi @ zp + gam @ uc
            done += tau
            zp, jumps = self._jumps(zp, jumps, t0 + done)
        if done == 0.0:
            return self.phi @ zp + self.gam @ uc, jumps
        phi, gam = self._zoh(self.Ts - done)
        return phi @ zp + gam @ uc, jumps

    def _jumps(self, zp, jumps, t_now):
        while jumps and jumps[0][0] <= t_now + 1e-12 * self.Ts:
            _, kind, data = jumps.pop(0)
            zp = zp.copy()
            if kind == "g":
                zp[self.nx + data] = 1.0
            else:
                j, strength = data
                zp[: self.nx] += self.plant.B[:, j] * strength
        return zp, jumps


# ----------------------------------------------------------------------------
# Entry point
# ----------------------------------------------------------------------------
def simulate(plant: Plant, laws=(), loading=None, *, t_end: float, dt: float, sample_rate: float | None = None,
             method: str = "auto", ivp_method: str = "Radau", rtol: float = 1e-8, atol: float = 1e-12,
             growth_limit: float = 100.0, max_events: int = 1000) -> SimulationResult:  # fmt: skip
    """Simulate the plant in closed loop with ``laws`` under ``loading``.

    Parameters
    ----------
    plant : Plant
    laws : law or sequence of laws
        From :func:`proportional`, :func:`derivative`, :func:`pd`, :func:`lti`,
        :func:`bang_bang`, :func:`saturation`, :func:`dead_zone`,
        :func:`callable_law`. Laws on the same input add. Negative-feedback
        convention u = -gain y (module docstring).
    loading : excitation, initial state, or their sum
        :func:`harmonic`, :func:`step`, :func:`impulse`, :func:`static_deflection`,
        :func:`mode_shape`, :func:`initial_state`, combined with ``+``.
    t_end, dt : float
        Duration and output sample interval [s]. On the exact path dt is also the
        step over which switching functions are checked for events (a sign change
        or a hump of the cubic Hermite interpolant), so it should resolve the
        shortest time between switches.
    sample_rate : float, optional
        Sampled-data control with a zero-order hold at this rate [Hz]; dt must be
        a whole multiple of 1/sample_rate. The sensor reads y(t_k) with the input
        held from the previous interval.
    method : {"auto", "exact", "ivp", "sampled"}
        "auto": "sampled" with a sample rate, "ivp" for user callables, else "exact".
    ivp_method, rtol, atol :
        solve_ivp settings for the "ivp" path.
    growth_limit : float
        A run stops as unstable when its energy norm sqrt(T + U) exceeds this
        factor times its maximum over the first half of the run so far (so by
        the stop it has grown by about growth_limit^2 from its start). A loop
        forced from rest grows polynomially, far below the default 100.
    max_events : int
        Switches allowed within one step before the run stops as "zeno".

    Returns
    -------
    SimulationResult
    """
    laws, items = _as_laws(laws), _items(loading)
    t = _grid(t_end, dt)
    gen = _generator(plant, items)
    method = _choose(method, laws, sample_rate)
    eig_rate = None
    if method == "sampled":
        runner = _Sampled(plant, laws, gen, t, sample_rate, growth_limit)
    else:
        loop = _Loop(plant, laws, gen)
        if loop.linear_only:
            eig_rate = float(loop.eigenvalues().real.max(initial=-np.inf))
        if method == "exact" and loop.calls:
            raise SimulationError("method 'exact': a user callable law needs method='ivp'")
        runner = (_Exact(loop, t, growth_limit, max_events) if method == "exact"
                  else _Ivp(loop, t, growth_limit, ivp_method, rtol, atol))  # fmt: skip
    with np.errstate(over="ignore", invalid="ignore"):  # growth is caught by the monitor, not by warnings
        run = runner.run()
    return _finish(plant, run, method, eig_rate)


def _choose(method, laws, sample_rate) -> str:
    if method not in ("auto", "exact", "ivp", "sampled"):
        raise SimulationError(f"method: {method!r} is not one of 'auto', 'exact', 'ivp', 'sampled'")
    if sample_rate is not None:
        if method not in ("auto", "sampled"):
            raise SimulationError(f"sample_rate: sampled-data runs use method='sampled', not {method!r}")
        if not sample_rate > 0:
            raise SimulationError(f"sample_rate: must be > 0 Hz, got {sample_rate!r}")
        return "sampled"
    if method == "sampled":
        raise SimulationError("method 'sampled': give sample_rate= [Hz]")
    if method == "auto":
        return "ivp" if any(isinstance(l, CallableLaw) for l in laws) else "exact"
    return method


def _finish(plant: Plant, run: _Run, method: str, eig_rate) -> SimulationResult:
    outputs = {}
    for name, (C, D, E) in plant.output_maps.items():
        y = run.x @ C.T + run.u @ D.T + run.du @ E.T
        outputs[name] = y[:, 0] if y.shape[1] == 1 else y
    unstable_eig = eig_rate is not None and eig_rate > 0
    stable = run.status == "completed" and not unstable_eig
    growth = _growth_rate(run.t if run.tV is None else run.tV, run.V) if run.status == "unstable" else None
    msg = run.message
    if unstable_eig and run.status == "completed":
        msg = f"closed loop unstable (max Re eigenvalue {eig_rate:.6g} 1/s); the run ended before the growth limit"
    elif run.status == "completed":
        msg = "completed"
    tip = outputs.get("tip_displacement")
    amp = float(np.abs(tip).max()) if tip is not None and tip.size else float("nan")
    ev_t = np.array([e[0] for e in run.events]) if run.events else np.zeros(0)
    ev_x = np.array([e[1] for e in run.events]) if run.events else np.zeros((0, plant.n_states))
    return SimulationResult(run.t, run.x, outputs, run.u, plant.inputs, plant.energies(run.x, run.u, run.du),
                            run.loop, stable, run.status, msg, run.stopped_at, amp, growth, eig_rate, method,
                            ev_t, ev_x)  # fmt: skip
