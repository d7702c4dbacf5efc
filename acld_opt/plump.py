r"""The second seed: Plump's Lyapunov bang-bang damper and the PVF2 constrained layer.

A reproduction of J. M. Plump's MIT SM thesis (seed
``../shared/seeds/plump-active-damping-thesis.md``, sections 2-4), built on the
Ritz model (:mod:`acld_opt.model`), the numpy simulator
(:mod:`acld_opt.simulate`) and the exact solution (:mod:`acld_opt.exact`).
Nothing here re-implements a beam: the plant is the model's state space with
the film as a tip moment alpha v, and the damper is the simulator's
``bang_bang`` law. ``docs/plump.md`` lists every figure against the seed's.

Parts
-----
1. Moment constant: measured against E_p d31 b (h_b + h_p)/2
   (:func:`moment_constants`).
2. Passive damping from the measured loss factor of each mode, as modal
   damping zeta_n = eta_n / 2 added to the simulator's plant
   (:func:`with_modal_damping`, :func:`damper_plant`).
3. The Lyapunov damper v = -Vc sgn(sensor), sampled (1 kHz) or continuous with
   event location; free decay, envelope, settling time, equivalent loss
   factor (:func:`run_damper`, :class:`DamperResult`).
4. The seed's half-cycle energy algorithm (section 2.3) as a fast one-mode
   estimator (:func:`half_cycle_envelope`).
5. Higher modes from the tip angular acceleration of section 3.5
   (:func:`modal_tip_slope`).
6. Passive constrained layer: eq 4.35-4.36, Ross-Kerwin-Ungar, and the exact
   modal loss factor for each end condition (:func:`cld_comparison`).
7. Active stresses, eqs 4.38-4.51 with the complex sqrt(G)
   (:func:`active_axial_stress`, :func:`active_shear_stress`,
   :func:`active_tip_moment`) and the model's held-beam solution they are
   checked against (:func:`held_beam_stresses`).

Definitions used throughout
---------------------------
*Envelope*: the peaks of |y(t)| (y = tip displacement for the first mode, tip
slope for higher modes), one per half cycle: the largest |y| between two sign
changes of y, refined by a parabola through the three samples around it.

*Settling time*: the last time |y(t)| exceeds ``settle_fraction`` (default 1%)
of its initial value |y(0)|, interpolated between samples; None if the run
ends before that.

*Equivalent loss factor* at an envelope peak A_i:
eta = -(1/pi) d ln A / d N, N = f_n t the number of cycles, by the central
difference over the neighbouring peaks (one cycle). For a linear system it
is the loss factor; for the bang-bang damper (a Coulomb-like friction, the
amplitude falls by a fixed amount per cycle) it grows as 1/A.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.linalg as sla

from . import simulate as S
from .problem import Problem, ProblemError, derived_moment_constant, load_problem
from .problem import moment_constant as measured_moment_constant

# ----------------------------------------------------------------------------
# The seed's data (figures quoted where they are compared)
# ----------------------------------------------------------------------------
#: Passive loss factors of each mode: steel from the abstract (one value for all
#: modes), aluminium mode 1 from the abstract and modes 2-5 from Table 3.4.
SEED_LOSS_FACTORS = {
    "plump_steel": (0.002,),
    "plump_aluminium": (0.0019, 0.0048, 0.0037, 0.0079, 0.0075),
}
#: First-mode free-decay initial tip deflection [m] (sections 3.3, 3.4).
SEED_TIP_DEFLECTION = {"plump_steel": 0.02, "plump_aluminium": 0.167}
#: Higher-mode initial peak tip angular acceleration [rad/s^2] by mode (section 3.5 / abstract).
SEED_TIP_ANGULAR_ACCELERATION = {"plump_aluminium": {2: 56.5, 3: 127.0}}
#: Published results the reproduction is compared with.
SEED_RESULTS = {
    "plump_steel": {
        "first_mode_hz": 6.0,  # footnote 2: "approximately 6 Hz"
        "passive_settling_s": "> 120",  # "over 2 minutes"
        "settling_s": {500.0: 8.0},
        "loss_factor_amplitude_m": 5e-4,
        "loss_factor": {100.0: 0.046, 200.0: 0.087, 500.0: 0.375},
    },
    "plump_aluminium": {
        "passive_settling_s": "> 409",
        "settling_s": {400.0: 126.0},
        "loss_factor_amplitude_m": 0.017,
        "loss_factor": {100.0: 0.030, 400.0: 0.080},
    },
}
#: Plump's passive CLD designs (Tables 4.1, 4.2): system loss factor from eq 4.35.
SEED_CLD_LOSS_FACTOR = {"plump_cld_pvf2": 0.098, "plump_cld_steel": 0.087}

DEFAULT_N_MODES = 6
SENSORS = ("tip_velocity", "tip_slope_rate")


def _problem(problem) -> Problem:
    """A Problem from a Problem or a path to a problem file."""
    return problem if isinstance(problem, Problem) else load_problem(Path(problem))


# ----------------------------------------------------------------------------
# 1. Moment constant
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class MomentConstants:
    """Measured and derived film moment constants of a bare beam.

    Attributes
    ----------
    measured : float or None
        alpha from the problem file (Plump's static test, eq 3.2) [N m/V].
    derived : float or None
        E_p d31 b (h_b + h_p) / 2 from the film data [N m/V].
    ratio : float or None
        measured / derived [-].
    """

    measured: float | None
    derived: float | None

    @property
    def ratio(self) -> float | None:
        if self.measured is None or self.derived is None:
            return None
        return self.measured / self.derived


def moment_constants(problem) -> MomentConstants:
    """Both moment constants of a bare beam with a bonded-film ``[actuator]``.

    Parameters
    ----------
    problem : Problem or path

    Returns
    -------
    MomentConstants
    """
    p = _problem(problem)
    if p.actuator is None:
        raise ProblemError(f"[actuator]: problem {p.name!r} has no bonded-film actuator")
    return MomentConstants(p.actuator.moment_constant, derived_moment_constant(p))


# ----------------------------------------------------------------------------
# 2. The plant with passive modal damping
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class BareModes:
    """Undamped modes of a bare-beam plant (no massless coordinates).

    Attributes
    ----------
    omega : ndarray
        omega_n [rad/s], ascending.
    shapes : ndarray
        Columns Phi_n (Ritz coordinates), mass-normalised Phi^T M Phi = I.
    tip_displacement, tip_slope : ndarray
        phi_n(L) [m] and phi_n'(L) [rad] per unit modal coordinate.
    loss_factors : ndarray
        Passive loss factor eta_n given to each mode [-].
    """

    omega: np.ndarray
    shapes: np.ndarray
    tip_displacement: np.ndarray
    tip_slope: np.ndarray
    loss_factors: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


def _per_mode(loss_factors, count: int) -> np.ndarray:
    """eta for ``count`` modes: modes past the list take its last value (no data
    for them; the last measured mode is the nearest estimate)."""
    eta = np.atleast_1d(np.asarray(loss_factors if loss_factors is not None else (0.0,), dtype=float))
    if eta.size == 0:
        eta = np.zeros(1)
    if np.any(eta < 0):
        raise ValueError(f"loss_factors: must be >= 0, got {eta.tolist()}")
    return np.concatenate([eta, np.full(max(0, count - eta.size), eta[-1])])[:count]


def bare_modes(plant: S.Plant, loss_factors=None) -> BareModes:
    """Undamped modes of ``plant`` from its M and K (generalised symmetric eigenproblem).

    Parameters
    ----------
    plant : simulate.Plant
        A bare beam: every Ritz coordinate has inertia.
    loss_factors : sequence of float, optional
        Passive eta_n to record per mode (see :func:`with_modal_damping`).
    """
    na = plant.n_second_order
    if plant.M.shape[0] != na:
        raise ValueError("modal damping: the plant has massless coordinates (a treated beam damps through its core)")
    w2, phi = sla.eigh(plant.stiffness, plant.M)
    cw = plant.output("tip_displacement")[0][0][:na]
    cs = plant.output("tip_slope")[0][0][:na]
    return BareModes(np.sqrt(w2), phi, cw @ phi, cs @ phi, _per_mode(loss_factors, na))


def with_modal_damping(plant: S.Plant, loss_factors) -> tuple[S.Plant, BareModes]:
    """Add hysteretic-equivalent viscous damping, mode by mode, to a bare-beam plant.

    C = M Phi diag(eta_n omega_n) Phi^T M, so Phi^T C Phi = diag(2 zeta_n omega_n)
    with zeta_n = eta_n / 2: each mode decays as exp(-eta_n omega_n t / 2), the
    measured loss factor at its own frequency (a constant-eta hysteretic model
    has no causal time-domain form; this equivalent is exact at each omega_n).

    Parameters
    ----------
    plant : simulate.Plant
        Bare beam, state x = [a, a'].
    loss_factors : float or sequence of float
        eta_n [-] of modes 1, 2, ...; modes past the list take its last value.

    Returns
    -------
    (Plant, BareModes)
        The damped plant (A and C modified) and its undamped modes.
    """
    modes = bare_modes(plant, loss_factors)
    na, M = plant.n_second_order, plant.M
    C = M @ modes.shapes @ np.diag(modes.loss_factors * modes.omega) @ modes.shapes.T @ M
    A = plant.A.copy()
    A[na : 2 * na, na : 2 * na] -= np.linalg.solve(M, C)
    return dataclasses.replace(plant, A=A, C=plant.C + C), modes


def passive_loss_factors(problem) -> tuple[float, ...]:
    """The seed's measured loss factors for a Plump beam (empty for other problems)."""
    return SEED_LOSS_FACTORS.get(_problem(problem).name, ())


def damper_plant(problem, *, n_modes: int = DEFAULT_N_MODES, loss_factors=None, moment_constant=None):
    """The simulator plant of a bare beam with its film, plus passive modal damping.

    Parameters
    ----------
    problem : Problem or path
        A bare beam with an ``[actuator]`` (tip moment alpha v).
    n_modes : int
        Ritz functions (6: modes to about 1 kHz for the steel beam).
    loss_factors : sequence of float, optional
        eta_n [-]; default :func:`passive_loss_factors` (none for other beams).
    moment_constant : {"measured", "derived"} or float, optional
        alpha [N m/V]; default the problem's (measured where given).

    Returns
    -------
    (Plant, BareModes, float)
        Plant with inputs ("voltage", "tip_force"), its modes, and alpha [N m/V].
    """
    from .model import build_model  # CasADi: only here, the simulator itself never needs it
    from .statespace import state_space

    p = _problem(problem)
    _check_bare(p)
    p = p.replace(**{"actuator.moment_constant": _alpha(p, moment_constant)})
    ss = state_space(build_model(p, n_modes), ("voltage", "tip_force"))
    eta = passive_loss_factors(p) if loss_factors is None else loss_factors
    plant, modes = with_modal_damping(S.Plant.from_state_space(ss), eta)
    return plant, modes, p.actuator.moment_constant


def _check_bare(p: Problem) -> None:
    if p.has_treatment or p.actuator is None:
        raise ProblemError(f"[actuator]: the bang-bang damper needs a bare beam with a film actuator;"
                           f" {p.name!r} has none")  # fmt: skip


def _alpha(p: Problem, choice) -> float:
    if choice is None:
        return measured_moment_constant(p)
    if choice == "measured":
        if p.actuator.moment_constant is None:
            raise ProblemError(f"[actuator] moment_constant: {p.name!r} gives no measured value")
        return p.actuator.moment_constant
    if choice == "derived":
        alpha = derived_moment_constant(p)
        if alpha is None:
            raise ProblemError(f"[actuator]: {p.name!r} lacks the film data to derive alpha")
        return alpha
    return float(choice)


# ----------------------------------------------------------------------------
# 3. Envelope, settling time, equivalent loss factor
# ----------------------------------------------------------------------------
def decay_envelope(t, y, half_period: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Peaks of |y|, one per half cycle, refined by a parabola through three samples.

    Parameters
    ----------
    t, y : array_like
        Sample times [s] and signal (any units).
    half_period : float, optional
        Half period of the decaying mode [s]. Given: one peak per interval between
        sign changes of y (a completed half cycle; intervals shorter than a quarter
        of it are ripple of higher modes or of the relay's chatter about zero and
        are skipped). Not given: every local maximum of |y|.

    Returns
    -------
    (times [s], amplitudes [units of y])
    """
    t, y = np.asarray(t, float), np.asarray(y, float)
    a = np.abs(y)
    if half_period is None:
        idx = np.flatnonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:])) + 1
    else:
        cross = np.flatnonzero(np.signbit(y[1:]) != np.signbit(y[:-1])) + 1
        bounds = np.r_[0, cross]
        idx = [lo + int(np.argmax(a[lo:hi])) for lo, hi in zip(bounds[:-1], bounds[1:])
               if t[hi - 1] - t[lo] >= 0.25 * half_period or lo == 0]  # fmt: skip
        idx = np.asarray(idx, dtype=int)
    return _refine_peaks(t, a, idx)


def _refine_peaks(t, a, idx) -> tuple[np.ndarray, np.ndarray]:
    """Vertex of the parabola through the samples around each peak (end samples kept as they are)."""
    idx = np.asarray(idx, dtype=int)
    inner = (idx > 0) & (idx < a.size - 1)
    tp, ap = t[idx].astype(float), a[idx].astype(float)
    i = idx[inner]
    lo, mid, hi = a[i - 1], a[i], a[i + 1]
    curv = lo - 2 * mid + hi
    s = np.where(curv < 0, 0.5 * (lo - hi) / np.where(curv < 0, curv, -1.0), 0.0)
    dt = t[i + 1] - t[i]
    tp[inner], ap[inner] = t[i] + s * dt, mid - 0.25 * (lo - hi) * s
    return tp, ap


def settling_time(t, y, fraction: float = 0.01) -> float | None:
    """Last time [s] at which |y| exceeds ``fraction`` of |y(0)| (None: not settled by the end)."""
    t, a = np.asarray(t, float), np.abs(np.asarray(y, float))
    thr = fraction * a[0]
    above = np.flatnonzero(a > thr)
    if not above.size:
        return 0.0
    k = above[-1]
    if k == a.size - 1:
        return None
    return float(t[k] + (t[k + 1] - t[k]) * (a[k] - thr) / (a[k] - a[k + 1]))


def equivalent_loss_factor(times, amplitudes, frequency_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """eta = -(1/pi) d ln A / d N at each interior envelope peak (N = f t cycles).

    Central differences over the two neighbouring peaks (one cycle apart):
    second-order accurate, and blind to the half-cycle alternation that an
    asymmetric static offset would give.

    Returns
    -------
    (amplitudes, eta) : ndarray
    """
    t, A = np.asarray(times, float), np.asarray(amplitudes, float)
    if A.size < 3:
        return np.zeros(0), np.zeros(0)
    ok = (A[:-2] > 0) & (A[2:] > 0)
    dlnA = np.log(A[2:][ok]) - np.log(A[:-2][ok])
    dN = frequency_hz * (t[2:][ok] - t[:-2][ok])
    return A[1:-1][ok], -dlnA / (math.pi * dN)


def _interp_in_amplitude(amplitude, A, values) -> float:
    """Linear interpolation in ln A (envelopes are ordered by decreasing amplitude)."""
    A, values = np.asarray(A, float), np.asarray(values, float)
    if A.size == 0 or not (A.min() <= amplitude <= A.max()):
        return float("nan")
    order = np.argsort(A)
    return float(np.interp(math.log(amplitude), np.log(A[order]), values[order]))


def one_cycle_loss_factor(times, amplitudes, amplitude: float) -> float:
    """The discrete log decrement ln(A / A') / pi over one cycle from a peak of ``amplitude``.

    A' (the peak one cycle later) comes from the local linear fit of the map
    A_n -> A_{n+2} over the three envelope pairs nearest in amplitude (a
    friction-like decay is a shift, A' = A - 2 c), so a peak of exactly
    ``amplitude`` need not have been sampled. This is what a reading of
    successive peaks of a trace gives, unlike the local derivative of
    :func:`equivalent_loss_factor`; the two differ where A falls by a large
    fraction in one cycle. nan if the envelope is too short or A' <= 0.
    """
    A = np.asarray(amplitudes, float)
    if A.size < 5:
        return float("nan")
    an, an2 = A[:-2], A[2:]
    near = np.argsort(np.abs(an - amplitude))[:3]
    slope, icpt = np.polyfit(an[near], an2[near], 1)
    after = slope * amplitude + icpt
    return float(math.log(amplitude / after) / math.pi) if after > 0 else float("nan")


@dataclass(eq=False)
class DamperResult:
    """A free decay under the Lyapunov bang-bang damper.

    Attributes
    ----------
    problem : str
    label : str
        What is reproduced (seed section, law, sensor, sampling, initial state).
    vc : float
        Control amplitude Vc [V].
    mode : int
        Mode excited initially (1-based).
    sensor : str
        Output whose sign the law uses (``tip_velocity`` [m/s] or ``tip_slope_rate`` [rad/s]).
    sample_rate : float or None
        Controller rate [Hz]; None: continuous law with event location.
    output, units : str
        Signal of the envelope (``tip_displacement`` [m] or ``tip_slope`` [rad]).
    frequency_hz : float
        Undamped frequency of ``mode`` in the model [Hz].
    moment_constant : float
        alpha [N m/V].
    loss_factors : ndarray
        Passive eta_n per mode [-].
    initial_amplitude : float
        |y(0)| [units].
    t, y : ndarray
        Samples [s] and the envelope signal (empty for the closed-form passive decay).
    envelope_t, envelope : ndarray
        Peaks of |y|: times [s], amplitudes [units].
    settling_time : float or None
        [s] (module docstring); None if not settled by ``t_end``.
    settle_fraction : float
    loss_amplitude, loss_factor : ndarray
        Equivalent loss factor against amplitude.
    method : str
        ``sampled``, ``exact`` (event location) or ``closed-form`` (Vc = 0).
    status : str
        The simulator's status.
    extra : dict
        ``half_cycle_settling_time_s`` (the estimator's) and ``residual_amplitude``
        (max |y| over the last five periods of the run [units]: a stuck offset or a
        chatter limit cycle of the relay).
    """

    problem: str
    label: str
    vc: float
    mode: int
    sensor: str
    sample_rate: float | None
    output: str
    units: str
    frequency_hz: float
    moment_constant: float
    loss_factors: np.ndarray
    initial_amplitude: float
    t: np.ndarray
    y: np.ndarray
    envelope_t: np.ndarray
    envelope: np.ndarray
    settling_time: float | None
    settle_fraction: float
    loss_amplitude: np.ndarray
    loss_factor: np.ndarray
    method: str
    status: str = "completed"
    extra: dict = field(default_factory=dict)

    def loss_factor_at(self, amplitude: float) -> float:
        """Equivalent loss factor at ``amplitude`` [units], interpolated in ln A (nan outside)."""
        return _interp_in_amplitude(amplitude, self.loss_amplitude, self.loss_factor)

    def one_cycle_loss_factor_at(self, amplitude: float) -> float:
        """ln(A_n / A_{n+1 cycle}) / pi from ``amplitude`` (see :func:`one_cycle_loss_factor`)."""
        return one_cycle_loss_factor(self.envelope_t, self.envelope, amplitude)

    def to_dict(self) -> dict:
        """JSON-ready summary: settling time, envelope, loss factor against amplitude."""
        seed = SEED_RESULTS.get(self.problem, {})
        return {
            "problem": self.problem,
            "label": self.label,
            "controller": "bang-bang",
            "vc_V": self.vc,
            "mode": self.mode,
            "sensor": self.sensor,
            "sample_rate_hz": self.sample_rate,
            "method": self.method,
            "status": self.status,
            "frequency_hz": self.frequency_hz,
            "moment_constant_N_m_per_V": self.moment_constant,
            "passive_loss_factors": self.loss_factors.tolist(),
            "envelope_output": self.output,
            "envelope_units": self.units,
            "initial_amplitude": self.initial_amplitude,
            "settle_fraction": self.settle_fraction,
            "settling_time_s": self.settling_time,
            "settling_definition": (f"last time |{self.output}| exceeds {self.settle_fraction:g} of its initial value"),
            "envelope": np.column_stack([self.envelope_t, self.envelope]).tolist(),
            "equivalent_loss_factor": np.column_stack([self.loss_amplitude, self.loss_factor]).tolist(),
            "seed": _jsonable(seed) if self.mode == 1 else {},
            **self.extra,
        }  # fmt: skip


def _jsonable(d: dict) -> dict:
    """Keys as strings (the seed's tables are keyed by voltage)."""
    return {str(k): (_jsonable(v) if isinstance(v, dict) else v) for k, v in d.items()}


# ----------------------------------------------------------------------------
# 4. The half-cycle energy algorithm (seed section 2.3)
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class HalfCycle:
    """Envelope from the half-cycle energy balance of one mode.

    Attributes
    ----------
    times, amplitudes : ndarray
        Envelope points every half period [s], amplitudes [units of the output].
    half_period : float
        pi / omega_d [s].
    drop : float
        Amplitude lost per half cycle to the active damper alone [units].
    settling_time : float or None
        Same definition as :class:`DamperResult` (estimated from the cosine
        within the last half cycle above the threshold).
    """

    times: np.ndarray
    amplitudes: np.ndarray
    half_period: float
    drop: float
    settling_time: float | None


def half_cycle_envelope(omega: float, shape_output: float, shape_slope: float, alpha: float, vc: float,
                        amplitude: float, loss_factor: float = 0.0, *, settle_fraction: float = 0.01,
                        floor: float = 1e-4, max_half_cycles: int = 1_000_000) -> HalfCycle:  # fmt: skip
    r"""Plump's single-mode simulation algorithm (section 2.3) as an energy balance per half cycle.

    The mode (mass-normalised, modal coordinate a) starts at rest at amplitude
    a_0. Over a half cycle from the turning point a_k to the next one a_{k+1}
    the energy 1/2 omega^2 a^2 loses

    * the work of the film, alpha Vc |phi'(L)| (a_k + a_{k+1}): v = -Vc sgn(w_xt(L))
      keeps its sign over the half cycle while the tip slope travels
      |phi'(L)| (a_k + a_{k+1});
    * the passive loss of the oscillation about the equilibrium that this constant
      moment shifts by c/2, c = 2 alpha Vc |phi'(L)| / omega^2: its energy
      1/2 omega^2 (a_k - c/2)^2 falls by the factor d^2 of a linear mode with
      zeta = eta/2 in half a damped period, d = exp(-pi zeta / sqrt(1 - zeta^2)).

    The balance then gives a_{k+1} = |(a_k - c/2) d - c/2|, exact for one mode
    with viscous damping and a sign law (to first order in eta it is the loss
    2 pi eta U per cycle that defines a loss factor). Without passive damping
    a_{k+1} = a_k - c, the seed's linear decay. The mode sticks once a_k <= c/2
    (the spring cannot overcome the constant moment); the last point is then a
    rest position inside that band.

    Parameters
    ----------
    omega : float
        Undamped modal frequency [rad/s].
    shape_output : float
        The output (tip displacement [m] or slope [rad]) per unit modal coordinate.
    shape_slope : float
        phi'(L) per unit modal coordinate [rad].
    alpha, vc : float
        Moment constant [N m/V] and control amplitude [V].
    amplitude : float
        Initial amplitude of the output [units].
    loss_factor : float
        Passive eta of the mode [-].
    settle_fraction : float
        Threshold of the settling time, relative to the initial amplitude.
    floor : float
        Stop once the amplitude is below ``floor`` times the initial one (a purely
        passive decay never ends).

    Returns
    -------
    HalfCycle
    """
    c = 2 * alpha * vc * abs(shape_slope) / omega**2
    zeta = loss_factor / 2
    d = math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    scale = abs(shape_output)
    a = abs(amplitude) / scale
    amps = [a]
    while a > c / 2 and len(amps) < max_half_cycles and a > floor * amps[0]:
        a = abs((a - c / 2) * d - c / 2)
        amps.append(a)
    half = math.pi / (omega * math.sqrt(1 - zeta**2))
    A = np.array(amps) * scale
    times = half * np.arange(A.size)
    return HalfCycle(times, A, half, c * scale, _half_cycle_settling(times, A, half, settle_fraction))


def _half_cycle_settling(times, A, half, fraction) -> float | None:
    thr = fraction * A[0]
    above = np.flatnonzero(A > thr)
    if not above.size:
        return 0.0
    k = above[-1]
    if k == A.size - 1:  # the beam sticks (or the list ends) above the threshold: never settles
        return None
    # |y| ~ A_k |cos(pi s / half)| after the peak: below thr at s = half arccos(thr / A_k) / pi
    return float(times[k] + half * math.acos(thr / A[k]) / math.pi)


def passive_settling_time(omega: float, loss_factor: float, fraction: float = 0.01) -> float:
    """Time [s] for the envelope exp(-eta omega t / 2) of a linear mode to fall to ``fraction``."""
    return math.log(1 / fraction) / (0.5 * loss_factor * omega)


# ----------------------------------------------------------------------------
# 3./5. The damper run
# ----------------------------------------------------------------------------
def modal_tip_slope(modes: BareModes, mode: int, tip_angular_acceleration: float) -> float:
    """Tip slope amplitude [rad] of mode ``mode`` (1-based) whose peak tip angular
    acceleration is ``tip_angular_acceleration`` [rad/s^2]: theta_0 = alpha_tip / omega_n^2.

    In a single mode theta(L, t) = theta_0 cos(omega_n t), so its angular
    acceleration peaks at omega_n^2 theta_0; the modal coordinate is
    theta_0 / |phi_n'(L)| (mass-normalised phi).
    """
    return tip_angular_acceleration / modes.omega[mode - 1] ** 2


def _defaults(p: Problem, mode: int, sensor, tip_deflection, tip_angular_acceleration):
    """Sensor, envelope output and initial amplitude of a run, from the seed where it gives them."""
    if sensor is None:
        # The experiment sensed the first mode by (integrated) linear tip velocity, the
        # higher modes by the angular accelerometer (seed 3.2, 3.4); sec. 3.2 notes the two
        # have the same sign in the first mode only.
        sensor = "tip_velocity" if mode == 1 else "tip_slope_rate"
    if sensor not in SENSORS:
        raise ValueError(f"sensor: must be one of {SENSORS}, got {sensor!r}")
    if tip_deflection is None and tip_angular_acceleration is None:
        if mode == 1 and p.name in SEED_TIP_DEFLECTION:
            tip_deflection = SEED_TIP_DEFLECTION[p.name]
        elif mode in SEED_TIP_ANGULAR_ACCELERATION.get(p.name, {}):
            tip_angular_acceleration = SEED_TIP_ANGULAR_ACCELERATION[p.name][mode]
        else:
            raise ProblemError(f"initial condition: the seed gives none for mode {mode} of {p.name!r};"
                               " pass tip_deflection= [m] or tip_angular_acceleration= [rad/s^2]")  # fmt: skip
    return sensor, tip_deflection, tip_angular_acceleration


def run_damper(problem, vc: float, *, mode: int = 1, sample_rate: float | None = 1000.0, t_end: float | None = None,
               n_modes: int = DEFAULT_N_MODES, sensor: str | None = None, tip_deflection: float | None = None,
               tip_angular_acceleration: float | None = None, initial: str = "mode", loss_factors=None,
               moment_constant=None, dt: float | None = None,
               settle_fraction: float = 0.01) -> DamperResult:  # fmt: skip
    """Free decay of a Plump beam under the Lyapunov damper v = -Vc sgn(sensor).

    Parameters
    ----------
    problem : Problem or path
        ``plump_steel`` or ``plump_aluminium`` (any bare beam with a film actuator).
    vc : float
        Control amplitude Vc [V] (>= 0; 0: passive decay, closed form).
    mode : int
        Mode released (1-based).
    sample_rate : float or None
        Controller rate [Hz] with a zero-order hold (1000 Hz in the experiment);
        None: continuous law with event location (slower: each switch is a root find).
    t_end : float, optional
        Duration [s]; default 1.2 x the half-cycle estimate of the settling time
        plus 5 periods (a relay keeps switching after the decay, so running long
        only costs time).
    n_modes : int
        Ritz functions of the plant.
    sensor : {"tip_velocity", "tip_slope_rate"}, optional
        Signal of the sign law; default tip velocity for mode 1 and tip slope rate
        (w_xt(L) as in eq 2.7) for higher modes, as in the experiment.
    tip_deflection : float, optional
        Initial tip deflection [m]; default the seed's for mode 1 (2 cm steel, 16.7 cm aluminium).
    tip_angular_acceleration : float, optional
        Initial peak tip angular acceleration [rad/s^2] (seed 3.5: 56.5 and 127 for
        aluminium modes 2 and 3), converted by :func:`modal_tip_slope`.
    initial : {"mode", "static"}
        "mode": the undamped mode shape, at rest, scaled to the amplitude; "static":
        the static tip-force deflection (it also holds some of the higher modes).
    loss_factors : sequence of float, optional
        Passive eta_n; default the seed's (:data:`SEED_LOSS_FACTORS`).
    moment_constant : {"measured", "derived"} or float, optional
        alpha; default the problem's measured value.
    dt : float, optional
        Output interval [s]; default 1/sample_rate, or 1e-3 s for the continuous law.
    settle_fraction : float
        Settling threshold relative to the initial amplitude.

    Returns
    -------
    DamperResult
    """
    p = _problem(problem)
    if vc < 0:
        raise ValueError(f"vc: must be >= 0 V, got {vc!r}")
    _check_bare(p)
    sensor, d0, acc0 = _defaults(p, mode, sensor, tip_deflection, tip_angular_acceleration)
    plant, modes, alpha = damper_plant(p, n_modes=n_modes, loss_factors=loss_factors, moment_constant=moment_constant)
    if not 1 <= mode <= modes.omega.size:
        raise ValueError(f"mode: must be 1..{modes.omega.size} for a {n_modes}-function model, got {mode}")
    k = mode - 1
    output, units = ("tip_displacement", "m") if d0 is not None else ("tip_slope", "rad")
    y0 = d0 if d0 is not None else modal_tip_slope(modes, mode, acc0)
    shape_out = modes.tip_displacement[k] if output == "tip_displacement" else modes.tip_slope[k]
    est = half_cycle_envelope(modes.omega[k], shape_out, modes.tip_slope[k], alpha, vc, y0, modes.loss_factors[k],
                              settle_fraction=settle_fraction)  # fmt: skip
    period = 2 * math.pi / modes.omega[k]
    label = _label(p, vc, mode, sensor, sample_rate, initial, output, y0, acc0, modes.loss_factors)
    common = dict(problem=p.name, vc=float(vc), mode=mode, sensor=sensor, output=output, units=units,
                  frequency_hz=float(modes.frequencies_hz[k]), moment_constant=alpha,
                  loss_factors=modes.loss_factors, initial_amplitude=abs(y0),
                  settle_fraction=settle_fraction)  # fmt: skip
    if vc == 0:
        return _passive_result(est, modes, k, label + "; closed form exp(-eta omega t / 2)", common, sample_rate)
    if t_end is None:
        t_end = 1.2 * (est.settling_time or est.times[-1]) + 5 * period
    if dt is None:
        dt = 1.0 / sample_rate if sample_rate else 1e-3
    ic = _initial_state(plant, modes, k, y0, output, initial)
    r = S.simulate(plant, S.bang_bang(sensor, vc, "voltage"), ic, t_end=t_end, dt=dt, sample_rate=sample_rate)
    y = r.outputs[output]
    ts, et, ea, residual = _decay(r.t, y, period, settle_fraction)
    la, lf = equivalent_loss_factor(et, ea, modes.frequencies_hz[k])
    extra = {"half_cycle_settling_time_s": est.settling_time, "residual_amplitude": residual}
    return DamperResult(label=label, sample_rate=sample_rate, t=r.t, y=y, envelope_t=et, envelope=ea,
                        settling_time=ts, loss_amplitude=la, loss_factor=lf, method=r.method, status=r.status,
                        extra=extra, **common)  # fmt: skip


def _initial_state(plant, modes: BareModes, k: int, y0: float, output: str, initial: str) -> S.InitialState:
    """The undamped mode k at rest (stays in its mode under modal damping), or the static deflection."""
    if initial == "mode":
        return S.mode_shape(plant, modes.shapes[:, k], y0, output)
    if initial == "static":
        if output != "tip_displacement":
            raise ValueError("initial='static': needs a tip deflection (first mode)")
        return S.static_deflection(plant, y0)
    raise ValueError(f"initial: must be 'mode' or 'static', got {initial!r}")


def _decay(t, y, period: float, fraction: float):
    """Settling time, envelope of the free decay and the residual amplitude after it.

    After the decay the relay keeps switching on a tiny residual motion (a stuck
    offset, or a chatter limit cycle): it is not part of the free decay, so the
    envelope ends one period after settling, and the largest |y| over the last
    five periods of the run is reported as the residual.
    """
    ts = settling_time(t, y, fraction)
    end = (ts if ts is not None else t[-1]) + period
    et, ea = decay_envelope(t, y, period / 2)  # t = 0 (released from rest) is the first peak
    keep = et <= end
    tail = np.abs(np.asarray(y)[t >= t[-1] - 5 * period])
    return ts, et[keep], ea[keep], float(tail.max())


def _passive_result(est: HalfCycle, modes: BareModes, k: int, label: str, common: dict, sample_rate) -> DamperResult:
    """Vc = 0: the mode decays linearly; envelope A0 exp(-eta omega t / 2) at the half-period peaks."""
    eta, omega = modes.loss_factors[k], modes.omega[k]
    if eta <= 0:
        raise ValueError("vc = 0 with no passive damping: the free vibration never decays")
    la, lf = est.amplitudes[1:-1], np.full(max(est.amplitudes.size - 2, 0), eta)
    ts = passive_settling_time(omega, eta, common["settle_fraction"])
    return DamperResult(label=label, sample_rate=sample_rate, t=np.zeros(0), y=np.zeros(0), envelope_t=est.times,
                        envelope=est.amplitudes, settling_time=ts, loss_amplitude=la, loss_factor=lf,
                        method="closed-form", **common)  # fmt: skip


def _label(p, vc, mode, sensor, sample_rate, initial, output, y0, acc0, eta) -> str:
    where = {"plump_steel": "seed sec. 3.3 (6 inch steel beam)", "plump_aluminium": "seed sec. 3.4-3.5 (aluminium arm)"}
    law = f"v = -{vc:g} V sgn({'w_t(L)' if sensor == 'tip_velocity' else 'w_xt(L)'})"
    rate = f"sampled at {sample_rate:g} Hz (zero-order hold)" if sample_rate else "continuous, event location"
    if vc == 0:
        law, rate = "no control (Vc = 0)", "passive free decay"
    ic = (f"mode {mode} released from rest with peak tip angular acceleration {acc0:g} rad/s^2"
          if acc0 is not None else f"{'mode ' + str(mode) if initial == 'mode' else 'static'} shape, tip {y0:g} m")
    return (f"Plump Lyapunov damper, {where.get(p.name, p.name)}: {law}, {rate}; {ic}; "
            f"passive eta {eta[mode - 1]:g} (modal damping); envelope of |{output}|")  # fmt: skip


# ----------------------------------------------------------------------------
# 6. Passive constrained layer: eq 4.35, Ross-Kerwin-Ungar, exact modal
# ----------------------------------------------------------------------------
def _layers(p: Problem):
    """Per-unit-width data of a treated beam: K1, K3 [N/m], D1, D3 [N m], beta [m], G2/h2 [N/m^3]."""
    if not p.has_treatment:
        raise ProblemError(f"[core]: problem {p.name!r} has no constrained layer")
    c, cl, b = p.core, p.constraining_layer, p.base
    K1, K3 = cl.youngs_modulus * cl.thickness, b.youngs_modulus * b.thickness
    D1, D3 = cl.youngs_modulus * cl.thickness**3 / 12, b.youngs_modulus * b.thickness**3 / 12
    beta = b.thickness / 2 + c.thickness + cl.thickness / 2
    return K1, K3, D1, D3, beta, c.shear_modulus / c.thickness


def bare_frequency(problem) -> float:
    """First natural frequency [Hz] of the base beam (with tip body) without the treatment (exact)."""
    from .exact import natural_frequencies

    p = _problem(problem)
    return float(natural_frequencies(p.replace(core=None, constraining_layer=None), 1, loss=False).frequencies_hz[0])


def _wavenumber2(p: Problem, frequency_hz: float) -> float:
    """p^2 = omega sqrt(rho b h3 / E3 I3) [1/m^2]: the bare beam's flexural wavenumber at f (Plump, eq 4.36)."""
    b = p.base
    D3 = b.youngs_modulus * b.thickness**3 / 12
    return 2 * math.pi * frequency_hz * math.sqrt(b.density * b.thickness / D3)


def plump_loss_factor(problem, frequency_hz: float | None = None) -> tuple[float, float]:
    """System loss factor of a passive CLD from Plump's eqs 4.35-4.36.

    eta = 12 phi eta2 (E1 h1 / E3 h3) (beta/h3)^2 / (1 + 2 phi + phi^2 (1 + eta2^2)),
    phi = g2 / (2 pi f E1 h1 h2) sqrt(E3 I3 / (rho b h3)), beta = h3/2 + h2 + h1/2.

    Parameters
    ----------
    problem : Problem or path
        A treated beam (the end conditions do not enter).
    frequency_hz : float, optional
        f [Hz]; default the bare beam's first frequency (:func:`bare_frequency`).

    Returns
    -------
    (eta, phi) : float
    """
    p = _problem(problem)
    f = bare_frequency(p) if frequency_hz is None else frequency_hz
    K1, K3, _, _, beta, g = _layers(p)
    eta2, h3 = p.core.loss_factor, p.base.thickness
    phi = g / (K1 * _wavenumber2(p, f))
    eta = 12 * phi * eta2 * (K1 / K3) * (beta / h3) ** 2 / (1 + 2 * phi + phi**2 * (1 + eta2**2))
    return eta, phi


@dataclass(frozen=True)
class RKU:
    """Ross-Kerwin-Ungar loss factor of a three-layer beam in a sinusoidal mode.

    Attributes
    ----------
    loss_factor : float
        eta = eta2 X Y / (1 + (2 + Y) X + (1 + Y)(1 + eta2^2) X^2) [-].
    shear_parameter : float
        X = (G2/h2) (1/K1 + 1/K3) / p^2 [-].
    geometric_parameter : float
        Y = K1 K3/(K1 + K3) beta^2 / (D1 + D3) [-].
    frequency_hz : float
        f defining the wavenumber p [Hz].
    """

    loss_factor: float
    shear_parameter: float
    geometric_parameter: float
    frequency_hz: float


def rku_loss_factor(problem, frequency_hz: float | None = None) -> RKU:
    r"""Ross-Kerwin-Ungar (RKU) system loss factor, the core carrying shear only.

    For a mode w = W sin(p x), the layers' axial equilibrium gives the core slip
    beta w_x / (1 + X*) and the complex flexural rigidity
    B* = (D1 + D3) [1 + Y X* / (1 + X*)], X* = X (1 + i eta2); eta = Im B*/Re B*
    is the expression in :class:`RKU` (Ross, Ungar & Kerwin 1959; Ungar 1962;
    Nashif, Jones & Henderson, *Vibration Damping*, 1985, ch. 7, with the core's
    extensional stiffness E2 = 0 as in Plump's assumption 2). Plump's eq 4.35 is
    its numerator with Y approximated by 12 (E1 h1/E3 h3)(beta/h3)^2 (K1 << K3,
    D1 << D3) and Y dropped from the denominator, i.e. valid for Y << 1.

    Parameters
    ----------
    problem : Problem or path
    frequency_hz : float, optional
        Frequency defining p, as in eq 4.36 (bare-beam wavenumber); default
        :func:`bare_frequency`.
    """
    p = _problem(problem)
    f = bare_frequency(p) if frequency_hz is None else frequency_hz
    K1, K3, D1, D3, beta, g = _layers(p)
    eta2 = p.core.loss_factor
    X = g * (1 / K1 + 1 / K3) / _wavenumber2(p, f)
    Y = K1 * K3 / (K1 + K3) * beta**2 / (D1 + D3)
    eta = eta2 * X * Y / (1 + (2 + Y) * X + (1 + Y) * (1 + eta2**2) * X**2)
    return RKU(eta, X, Y, f)


@dataclass(frozen=True)
class CLDRow:
    """One end condition of a passive CLD design.

    Attributes
    ----------
    root, tip : str
        Constraining-layer end conditions.
    frequency_hz : float
        First natural frequency of the treated beam (exact) [Hz].
    model_loss_factor, exact_loss_factor : float
        First-mode loss factor of the Ritz model (modal_analysis) and of the exact solution [-].
    """

    root: str
    tip: str
    frequency_hz: float
    model_loss_factor: float
    exact_loss_factor: float


@dataclass(frozen=True)
class CLDComparison:
    """Eq 4.35, RKU and the beam's own loss factor side by side (first mode).

    Attributes
    ----------
    problem : str
    seed : float or None
        The seed's printed system loss factor.
    plump, phi : float
        Eq 4.35 and its shear parameter (eq 4.36).
    rku : RKU
    rows : tuple of CLDRow
        root in (clamped, free) x tip in (free, tied).
    """

    problem: str
    seed: float | None
    plump: float
    phi: float
    rku: RKU
    rows: tuple

    def row(self, root: str, tip: str) -> CLDRow:
        return next(r for r in self.rows if r.root == root and r.tip == tip)


def cld_comparison(problem, *, n_modes: int = 14, frequency_hz: float | None = None) -> CLDComparison:
    """Passive CLD loss factors of the first mode by three routes, for every layer end condition.

    Parameters
    ----------
    problem : Problem or path
        ``plump_cld_pvf2`` (Table 4.1) or ``plump_cld_steel`` (Table 4.2).
    n_modes : int
        Ritz functions of the model (14 converges the first loss factor to ~1e-9).
    frequency_hz : float, optional
        f of eqs 4.35/RKU; default the bare beam's first frequency.

    Returns
    -------
    CLDComparison
    """
    from .exact import natural_frequencies
    from .modal import modal_analysis
    from .model import build_model

    p = _problem(problem)
    f = bare_frequency(p) if frequency_hz is None else frequency_hz
    eta_p, phi = plump_loss_factor(p, f)
    rows = []
    for root in ("clamped", "free"):
        for tip in ("free", "tied"):
            q = p.replace(**{"constraining_layer.root": root, "constraining_layer.tip": tip})
            m = modal_analysis(build_model(q, n_modes), 1)
            e = natural_frequencies(q, 1)
            rows.append(CLDRow(root, tip, float(e.frequencies_hz[0]), float(m.loss_factors[0]),
                               float(e.loss_factors[0])))  # fmt: skip
    return CLDComparison(p.name, SEED_CLD_LOSS_FACTOR.get(p.name), eta_p, phi, rku_loss_factor(p, f), tuple(rows))


# ----------------------------------------------------------------------------
# 7. Active stresses (eqs 4.37-4.52) and the model's held-beam solution
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class ActiveParameters:
    """Plump's nondimensional groups in SI form.

    Attributes
    ----------
    G : complex
        lambda^2 L^2 = (g2* L^2 / h1 h2)(1/E1 + h1/(h3 E3)), eq 4.16 [-], with
        g2* = G2 (1 + i eta2) when ``loss``.
    A : float
        L b h1 beta E1 E3 h3 / (E3 I3 (h3 E3 + h1 E1)), eq 4.18 [-].
    lam : complex
        sqrt(G) / L, the complex square root [1/m] (principal branch, Re > 0).
    K_eff : float
        K1 K3 / (K1 + K3) [N/m].
    beta : float
        h3/2 + h2 + h1/2 [m].
    strain_per_volt : float
        d31 / h1 [1/V] (V = v d31 / h1, eq 4.15).
    """

    G: complex
    A: float
    lam: complex
    K_eff: float
    beta: float
    strain_per_volt: float


def active_parameters(problem, loss: bool = True) -> ActiveParameters:
    """G, A and the complex lambda of eqs 4.16, 4.18 for a treated beam.

    The physics notes (sec. 5): eqs 4.38-4.51 print sqrt(|G|), exact only for a
    real G; with the complex core modulus the solution of 4.37 needs the complex
    sqrt(G) (the principal root; cosh, tanh and sinh are even/odd so the branch
    does not matter).
    """
    p = _problem(problem)
    K1, K3, _, D3, beta, g = _layers(p)
    L, b = p.beam.length, p.beam.width
    gstar = g * (1 + 1j * p.core.loss_factor) if loss else complex(g)
    G = gstar * (1 / K1 + 1 / K3) * L**2
    K_eff = K1 * K3 / (K1 + K3)
    A = L * b * beta * K_eff / (b * D3)  # E3 I3 = b D3
    d31 = p.constraining_layer.d31
    return ActiveParameters(complex(G), A, complex(np.sqrt(complex(G))) / L, K_eff, beta,
                            (d31 / p.constraining_layer.thickness) if d31 is not None else float("nan"))  # fmt: skip


def _cosh_ratio(a, b):
    """cosh(a) / cosh(b) for 0 <= Re a <= Re b, without overflow (a stiff core has |lam L| >> 1)."""
    return np.exp(a - b) * (1 + np.exp(-2 * a)) / (1 + np.exp(-2 * b))


def _sinh_ratio(a, b):
    """sinh(a) / cosh(b) for 0 <= Re a <= Re b, without overflow."""
    return np.exp(a - b) * (1 - np.exp(-2 * a)) / (1 + np.exp(-2 * b))


def _strain(ap: ActiveParameters, voltage, strain):
    if (voltage is None) == (strain is None):
        raise ValueError("give exactly one of voltage= [V] and strain= [-]")
    return strain if strain is not None else voltage * ap.strain_per_volt


def _check_ends(p: Problem):
    cl = p.constraining_layer
    if (cl.root, cl.tip) != ("free", "tied"):
        raise ProblemError("active stresses (eqs 4.38-4.51): derived for a layer free at the root and tied at the tip,"
                           f" got root = {cl.root!r}, tip = {cl.tip!r}")  # fmt: skip


def active_axial_stress(problem, x, *, voltage=None, strain=None, loss: bool = True) -> np.ndarray:
    """Active normal stress in the constraining layer, eq 4.38, in Pa.

    sigma1_V(x) = (K_eff eps / h1) [cosh(lam x) - 1 - tanh(lam L) sinh(lam x)],
    the dimensional form of sigma = VA [...] (sigma = sigma1 L b h1 beta / E3 I3,
    eq 4.17): the solution of 4.37 with the beam held (W = 0), sigma1(0) = 0
    (free root, 4.32) and sigma1'(L) = 0 (no core shear at the tied tip, 4.33).

    Parameters
    ----------
    problem : Problem or path
        Treated beam, layer free at the root and tied at the tip.
    x : array_like
        Stations [m].
    voltage, strain : float
        Control voltage v [V] (needs d31) or piezo strain eps [-] (one of them).
    loss : bool
        Complex core modulus G2 (1 + i eta2) (then the stress is a complex amplitude).

    Returns
    -------
    ndarray (complex)
    """
    p = _problem(problem)
    _check_ends(p)
    ap = active_parameters(p, loss)
    eps, lL = _strain(ap, voltage, strain), ap.lam * p.beam.length
    # cosh(lam x) - tanh(lam L) sinh(lam x) = cosh(lam (L - x)) / cosh(lam L)
    N1 = ap.K_eff * eps * (_cosh_ratio(ap.lam * (p.beam.length - np.asarray(x, dtype=float)), lL) - 1)
    return N1 / p.constraining_layer.thickness


def active_shear_stress(problem, x, *, voltage=None, strain=None, loss: bool = True) -> np.ndarray:
    """Active core shear stress, eq 4.39, in Pa.

    tau2_V(x) = d(h1 sigma1_V)/dx = K_eff eps lam [sinh(lam x) - tanh(lam L) cosh(lam x)]
    (eq 4.11 read as tau2 = h1 d sigma1/dx, physics notes sec. 5; nondimensional
    tau = VA sqrt(G) f(X), eq 4.40).
    """
    p = _problem(problem)
    _check_ends(p)
    ap = active_parameters(p, loss)
    eps, lL = _strain(ap, voltage, strain), ap.lam * p.beam.length
    # sinh(lam x) - tanh(lam L) cosh(lam x) = -sinh(lam (L - x)) / cosh(lam L)
    return -ap.K_eff * eps * ap.lam * _sinh_ratio(ap.lam * (p.beam.length - np.asarray(x, dtype=float)), lL)


def active_tip_stress(problem, *, voltage=None, strain=None, loss: bool = True) -> complex:
    """sigma1_V(L) = (K_eff eps / h1)(1 / cosh(lam L) - 1) [Pa], eq 4.51."""
    p = _problem(problem)
    _check_ends(p)
    ap = active_parameters(p, loss)
    eps = _strain(ap, voltage, strain)
    return complex(ap.K_eff * eps * (_cosh_ratio(0.0, ap.lam * p.beam.length) - 1) / p.constraining_layer.thickness)


def active_tip_moment(problem, *, voltage=None, strain=None, loss: bool = True) -> complex:
    """Moment of the layer's active force on the tip body, b beta h1 sigma1_V(L) [N m].

    This is the boundary term of eq 4.30 whose work is eq 4.52. In the limit of a
    rigid core (lam L -> infinity) it tends to -b beta K_eff eps, the bonded-film
    moment alpha v with arm beta (Bailey's result, end of seed sec. 4.3).
    """
    p = _problem(problem)
    ap = active_parameters(p, loss)
    return p.beam.width * ap.beta * p.constraining_layer.thickness * active_tip_stress(
        p, voltage=voltage, strain=strain, loss=loss)  # fmt: skip


def held_beam_stresses(problem, x, *, strain: float, n_modes: int = 16, loss: bool = True):
    """The Ritz model's static response to a piezo strain with the beam held (w = 0).

    Eq 4.37's assumption "modal displacement of the beam zero" means no bending
    at all: the transverse coordinates are fixed at zero and only the axial ones
    (u3 and the core slip) solve K_aa q_a = B_a eps. The layer stress is
    K1 (u1_x - eps)/h1 and the core shear G2* gamma.

    Parameters
    ----------
    problem : Problem or path
    x : array_like
        Stations [m].
    strain : float
        eps [-].
    n_modes : int
        Ritz functions per field.
    loss : bool
        Complex core modulus (the quasi-static harmonic response).

    Returns
    -------
    (sigma1 [Pa], tau2 [Pa]) : complex ndarray
    """
    from .model import build_model

    p = _problem(problem)
    model = build_model(p, n_modes)
    K = model.complex_stiffness() if loss else model.stiffness.astype(complex)
    B = model.input_matrix(("strain",))[:, 0]
    free = np.ones(model.n_coordinates, dtype=bool)
    free[model.field_slice("w")] = False
    q = np.zeros(model.n_coordinates, dtype=complex)
    q[free] = np.linalg.solve(K[np.ix_(free, free)], B[free] * strain)
    x = np.asarray(x, dtype=float)
    K1, h1 = model.params["E1"] * model.params["h1"], model.params["h1"]
    g = model.params["G2"] * ((1 + 1j * model.params["eta"]) if loss else 1.0)
    sigma = K1 * (model.field_rows("u1", x, 1) @ q - strain) / h1
    tau = g * (model.field_rows("s", x) @ q) / model.params["h2"]
    return sigma, tau
