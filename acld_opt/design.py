"""Feedback gain design on the continuous-time model: Lyapunov-constrained NLP,
LMI certificate, python-control baselines.

Life cycle (do-mpc style): ``DesignSettings`` (data) -> ``design_plant`` (a
reduced, energy-scaled model of the problem) -> ``optimise_gains`` (CasADi +
IPOPT) -> ``certify`` (cvxpy LMI, independent of the NLP) -> results.

Law: eps = -K y with y the fed-back outputs (``law``), K free in sign; the
optimiser finds the sign that helps. Objectives, all of the closed loop from
the problem's excitation input d (scaled by its amplitude) to the tip
displacement z:

* ``amplitude``: steady tip amplitude at the excitation frequency [m];
* ``harmonic``: |w(L)|^2 + r |eps|^2 of the steady response at the excitation
  frequency [m^2] (what an online tuner can measure per period);
* ``h2``: ||z||_2^2 + r ||eps||_2^2 for an impulse in d (the H2 norm squared
  of [z; sqrt(r) eps]) [m^2 s];
* ``peak``: largest |z(i omega)| over a band [m];
* ``decay``: the closed-loop decay rate alpha (maximised) [1/s].

Stability is a constraint: P = L L^T with diag(L) >= delta and
(A_cl + alpha I)^T P + P (A_cl + alpha I) + Q = 0, Q > 0, so every feasible
point has A_cl + alpha I Hurwitz (Lyapunov). The actuator limit (max strain,
or max voltage through d31/h1) bounds the strain amplitude at the design load.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .problem import Problem, ProblemError

OBJECTIVES = ("amplitude", "harmonic", "h2", "peak", "decay")
LAWS = {
    "displacement": ("tip_displacement",),
    "velocity": ("tip_velocity",),
    "slope_rate": ("tip_slope_rate",),
    "pd": ("tip_displacement", "tip_velocity"),
    "u1_rate": ("u1_tip_rate",),
    "state": (),
}


@dataclass(frozen=True)
class DesignSettings:
    """What to design.

    Attributes
    ----------
    objective : str
        One of :data:`OBJECTIVES`.
    law : str
        One of :data:`LAWS` (``state``: full-state feedback on the reduced model;
        ``u1_rate``: the constraining layer's tip velocity u1_t(L), which responds
        to the strain rate, so that the strain becomes a state of the loop).
    n_modes : int
        Bending modes kept in the design model.
    alpha : float
        Required decay margin [1/s] (>= 0).
    control_weight : float or None
        r of the h2 objective [m^2 per unit strain^2]; None: (|c| / 10)^2 so that
        the strain is weighed like a tenth of the tip deflection it causes statically.
    band : (float, float) or None
        [rad/s] for ``peak``; None: 0.5 to 1.5 times the first frequency.
    gain_max : float
        Bound on |K| entries, in units scaled by the static sensitivity (K |c| <= gain_max).
    """

    objective: str = "h2"
    law: str = "velocity"
    n_modes: int = 4
    alpha: float = 0.0
    control_weight: float | None = None
    band: tuple[float, float] | None = None
    gain_max: float = 1e3

    def __post_init__(self):
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective: must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.law not in LAWS:
            raise ValueError(f"law: must be one of {tuple(LAWS)}, got {self.law!r}")
        if not (isinstance(self.n_modes, int) and self.n_modes >= 1):
            raise ValueError(f"n_modes: must be a whole number >= 1, got {self.n_modes!r}")
        if not self.alpha >= 0:
            raise ValueError(f"alpha: must be >= 0 1/s, got {self.alpha!r}")
        if self.control_weight is not None and not self.control_weight > 0:
            raise ValueError(f"control_weight: must be > 0, got {self.control_weight!r}")
        if self.band is not None and not (0 <= self.band[0] < self.band[1]):
            raise ValueError(f"band: must be (low, high) rad/s with 0 <= low < high, got {self.band!r}")
        if not self.gain_max > 0:
            raise ValueError(f"gain_max: must be > 0, got {self.gain_max!r}")


@dataclass
class DesignPlant:
    """z' = A z + b_u eps + b_d d on the reduced model; y = C_y z, tip w = c_z z."""

    A: np.ndarray
    b_u: np.ndarray
    b_d: np.ndarray
    C_y: np.ndarray
    c_z: np.ndarray
    outputs: tuple[str, ...]
    omega_d: float
    load_input: str
    load_amplitude: float
    static_sensitivity: float  # dw(L)/d eps [m]
    strain_limit: float | None
    first_frequency: float  # [rad/s]
    reduced: object = field(repr=False)
    ss: object = field(repr=False)
    q_stability: np.ndarray | None = field(default=None, repr=False)  # Q of the stability-only Lyapunov constraint
    strain_row: np.ndarray | None = field(default=None, repr=False)  # eps = strain_row x when eps is a state
    base: "DesignPlant | None" = field(default=None, repr=False)  # the plant before the strain became a state
    rate_law: tuple[float, float] | None = None  # (D, E) of the fed-back output y = C x + D eps + E eps'

    def physical_gains(self, K: np.ndarray) -> np.ndarray:
        """The gains of eps = -K y. For a rate law the NLP's gain is K1 of eps' = -K1 eps - C x / E,
        and K = 1 / (K1 E - D)."""
        if self.rate_law is None:
            return K
        D, E = self.rate_law
        return 1.0 / (K * E - D)

    def strain(self, K):
        """Row r with eps = r x in the closed loop (numpy or CasADi gains)."""
        if self.strain_row is not None:
            return self.strain_row if isinstance(K, np.ndarray) else ca.DM(self.strain_row).T
        return -(K @ self.C_y) if isinstance(K, np.ndarray) else -ca.mtimes(K.T, ca.DM(self.C_y))

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        return self.A - np.outer(self.b_u, K @ self.C_y)


def design_plant(problem: Problem, settings: DesignSettings, model=None) -> DesignPlant:
    """The design model of ``problem``: ``settings.n_modes`` modes, Kelvin-Voigt core."""
    from .model import build_model
    from .reduce import modal_reduction
    from .statespace import state_space

    exc = problem.excitation
    if exc is None:
        raise ProblemError("[excitation]: a design needs the load (kind, amplitude, frequency)")
    load = "tip_force" if exc.kind == "tip-force" else "line_load"
    inputs = ("strain", load) if problem.has_treatment else ("voltage", load)
    ss = state_space(model or build_model(problem), inputs)
    outputs = ("tip_displacement", "tip_velocity", "tip_slope_rate")
    # Truncated, not residualised: a residualised model has feedthrough (also from the load
    # to the tip and on rate outputs), which static feedback and H2 cannot carry.
    red = modal_reduction(ss, settings.n_modes, outputs, method="truncate")
    names = LAWS[settings.law] or ()
    if settings.law == "u1_rate":
        C_y = np.zeros((1, red.n_states))  # replaced by the augmented plant below
    else:
        C_y = np.vstack([red.output(n)[0] for n in names]) if names else np.eye(red.n_states)
    c_z, _ = red.output("tip_displacement")
    static = float(c_z @ np.linalg.solve(-red.A, red.B[:, 0]) + red.output("tip_displacement")[1][0])
    plant = DesignPlant(
        A=red.A, b_u=red.B[:, 0], b_d=red.B[:, 1] * exc.amplitude, C_y=C_y, c_z=c_z,
        outputs=names or tuple(f"z{i}" for i in range(red.n_states)), omega_d=exc.frequency,
        load_input=load, load_amplitude=exc.amplitude, static_sensitivity=static,
        strain_limit=_strain_limit(problem), first_frequency=2 * np.pi * red.frequencies_hz[0],
        reduced=red, ss=ss,
    )  # fmt: skip
    return _with_rate_output(plant, names[0]) if settings.law == "u1_rate" else plant


def _with_rate_output(plant: DesignPlant, name: str) -> DesignPlant:
    """Static feedback of an output with y = C x + D eps + E eps' (E != 0) makes the strain
    a state: eps' = -(1 + K D)/(K E) eps - C x / E. With v = eps' as the input of the plant
    augmented by eps, that is static feedback v = -K1 eps, K1 = (1 + K D)/(K E), of a fixed
    augmented A: the Lyapunov NLP then applies unchanged, over K1."""
    C, D, E = plant.ss.output(name)
    red = plant.reduced
    if abs(E[1]) > 0 or abs(D[1]) > 0:
        raise ValueError(f"law: {name} responds directly to the load; not supported")
    Cr = np.real(C @ red.T_inv)  # on the kept modes
    n = plant.n
    A = np.block([[plant.A, plant.b_u[:, None]], [-(Cr / E[0])[None, :], np.zeros((1, 1))]])
    e = np.r_[np.zeros(n), 1.0]
    return DesignPlant(**{**plant.__dict__, "A": A, "b_u": e, "b_d": np.r_[plant.b_d, 0.0], "C_y": e[None, :],
                          "c_z": np.r_[plant.c_z, 0.0], "strain_row": e, "base": plant,
                          "rate_law": (float(D[0]), float(E[0]))})  # fmt: skip


def _strain_limit(problem: Problem) -> float | None:
    cl = problem.constraining_layer
    if cl is None:
        return None
    if cl.max_strain is not None:
        return cl.max_strain
    if cl.max_voltage is not None:
        return abs(cl.d31) * cl.max_voltage / cl.thickness
    return None


# ---------------------------------------------------------------------------------
# Objectives evaluated numerically (the same definitions the NLP uses)
# ---------------------------------------------------------------------------------
def frequency_response(plant: DesignPlant, K: np.ndarray, omega: float) -> tuple[complex, complex]:
    """Complex amplitudes (tip displacement [m], strain [-]) of the closed loop under
    the design load (its amplitude included) at ``omega`` [rad/s]."""
    Acl = plant.closed_loop(K)
    x = np.linalg.solve(1j * omega * np.eye(plant.n) - Acl, plant.b_d)
    return complex(plant.c_z @ x), complex(plant.strain(K) @ x)


def h2_cost(plant: DesignPlant, K: np.ndarray, r: float) -> float:
    """||z||^2 + r ||eps||^2 for an impulse in the load [m^2 s]."""
    import scipy.linalg as sla

    Acl = plant.closed_loop(K)
    if np.max(np.linalg.eigvals(Acl).real) >= 0:
        return np.inf
    k = plant.strain(K)
    P = sla.solve_continuous_lyapunov(Acl.T, -(np.outer(plant.c_z, plant.c_z) + r * np.outer(k, k)))
    return float(plant.b_d @ P @ plant.b_d)


def objective_value(plant: DesignPlant, K: np.ndarray, settings: DesignSettings) -> float:
    """The design objective at gains ``K`` (numpy; for checks and baselines)."""
    if settings.objective == "amplitude":
        return abs(frequency_response(plant, K, plant.omega_d)[0])
    if settings.objective == "h2":
        return h2_cost(plant, K, _weight(plant, settings))
    if settings.objective == "harmonic":
        z, eps = frequency_response(plant, K, plant.omega_d)
        return abs(z) ** 2 + _weight(plant, settings) * abs(eps) ** 2
    if settings.objective == "peak":
        return max(abs(frequency_response(plant, K, w)[0]) for w in _band_grid(plant, settings))
    return float(-np.max(np.linalg.eigvals(plant.closed_loop(K)).real))


def _weight(plant: DesignPlant, settings: DesignSettings) -> float:
    return settings.control_weight if settings.control_weight is not None else (plant.static_sensitivity / 10) ** 2


def _band_grid(plant: DesignPlant, settings: DesignSettings, points: int = 60) -> np.ndarray:
    lo, hi = settings.band or (0.5 * plant.first_frequency, 1.5 * plant.first_frequency)
    return np.linspace(lo, hi, points)


# ---------------------------------------------------------------------------------
# The NLP
# ---------------------------------------------------------------------------------
@dataclass
class GainSolution:
    """Result of :func:`optimise_gains`; ``success`` False says why in ``status``."""

    K: np.ndarray
    objective: float
    success: bool
    status: str
    iterations: int
    solve_time: float
    decay_rate: float  # -max Re eig(A_cl) [1/s]
    strain_amplitude: float  # at the design load [-]
    settings: DesignSettings
    outputs: tuple[str, ...]
    physical: np.ndarray | None = None  # the gains of eps = -K y where the NLP works on another variable

    def gains(self) -> dict[str, float]:
        """Gains of eps = -K y by output name."""
        K = self.K if self.physical is None else self.physical
        return {name: float(k) for name, k in zip(self.outputs, K)}


def gain_units(plant: DesignPlant) -> np.ndarray:
    """A natural unit for each gain: the one that cancels the static sensitivity at the
    first mode (output i responds y_i / w(L) there), so the NLP's variables are O(1)."""
    if plant.rate_law is not None:  # K1 = (1 + K D)/(K E) is D/E at infinite K
        return np.array([abs(plant.rate_law[0] / plant.rate_law[1])])
    lam, V = np.linalg.eig(plant.A)
    v = V[:, np.argmin(np.abs(lam))]
    ratio = np.abs(plant.C_y @ v) / max(abs(plant.c_z @ v), 1e-300)
    return 1.0 / (abs(plant.static_sensitivity) * np.maximum(ratio, 1e-2 * ratio.max()))


def optimise_gains(plant: DesignPlant, settings: DesignSettings, K0=None) -> GainSolution:
    """Solve the Lyapunov-constrained gain NLP from the starts of :func:`starting_gains`
    (or ``K0``) and keep the best successful solution (else the last failure)."""
    if settings.objective == "amplitude" and plant.strain_limit is None:
        raise ProblemError(
            "[constraining_layer] max_strain: the amplitude objective needs an actuator limit (max_strain or max_voltage)"
            " to be a bounded design problem"
        )
    starts = [np.asarray(K0, dtype=float)] if K0 is not None else starting_gains(plant, settings)
    if not starts:
        raise ValueError(f"law {settings.law!r}: no stabilising start on the gain grid")
    best = None
    for start in starts:
        sol = _solve_once(plant, settings, start)
        if sol.success and (best is None or not best.success or sol.objective < best.objective):
            best = sol
        elif best is None or not best.success:
            best = sol if best is None else best
    return best


def starting_gains(plant: DesignPlant, settings: DesignSettings, points: int = 41) -> list[np.ndarray]:
    """Starts for the local NLP: the best stabilising gains of a coarse grid (both
    signs, magnitudes over six decades of the natural gain unit, each output alone
    and, for two outputs, in pairs), then zero. ``state``: the LQR gain, which is
    the h2 optimum itself."""
    m = plant.C_y.shape[0]
    if settings.law == "state":
        return [lqr_baseline(plant, settings)["K"], np.zeros(m)]
    units = gain_units(plant)
    mags = np.r_[0.0, np.logspace(-3, 3, points // 2)]
    axis = np.r_[-mags[::-1], mags[1:]]
    if plant.rate_law is not None:  # passive gains K > 0: K1 = D/E (1 + 1/(K D))
        axis = np.sign(plant.rate_law[0] / plant.rate_law[1]) * (1 + np.logspace(-4, 4, points))
    if m == 1:
        grid = [np.array([g]) for g in axis]
    else:
        coarse = axis[:: max(1, axis.size // 21)]
        grid = [np.array([g1, g2]) for g1 in coarse for g2 in coarse]
    sign = -1.0 if settings.objective == "decay" else 1.0  # decay is maximised
    scored = []
    for g in grid:
        K = g * units
        if plant.rate_law is not None and not np.all(plant.physical_gains(K) > 0):
            continue  # passive rate feedback only (see _solve_balanced)
        if np.max(np.linalg.eigvals(plant.closed_loop(K)).real) >= -settings.alpha:
            continue
        if plant.strain_limit is not None and abs(frequency_response(plant, K, plant.omega_d)[1]) > plant.strain_limit:
            continue
        v = sign * objective_value(plant, K, settings)
        if np.isfinite(v):
            scored.append((v, tuple(K)))
    scored.sort()
    best = [np.array(k) for _, k in scored[:2]]
    return best if plant.rate_law is not None else best + [np.zeros(m)]  # K1 = 0 is an active gain


def _with_outputs(plant: DesignPlant, C_y, outputs) -> DesignPlant:
    return DesignPlant(**{**plant.__dict__, "C_y": C_y, "outputs": tuple(outputs)})


def _solve_once(plant: DesignPlant, settings: DesignSettings, K0: np.ndarray) -> GainSolution:
    """One IPOPT solve in coordinates balanced at the start (P = I there): the Lyapunov
    matrix of lightly damped modes is otherwise orders of magnitude larger than that
    of the others, and its Cholesky factor a badly scaled unknown."""
    bal = _balanced(plant, settings, K0)
    sol = _solve_balanced(bal, settings, K0)
    sol.outputs = plant.outputs
    # A local solver that ends worse than a stabilising start has not found an optimum
    # (it can stop "at an acceptable level" on a flat objective): say so.
    start = _start_value(plant, settings, K0)
    worse = (start is not None and np.isfinite(sol.objective)
             and _better(settings, start, sol.objective, rtol=1e-9))  # fmt: skip
    if sol.success and worse:
        sol.success = False
        sol.status = f"{sol.status}; ended worse than its start ({sol.objective:.6g} vs {start:.6g})"
    return sol


def _start_value(plant, settings, K0):
    if np.max(np.linalg.eigvals(plant.closed_loop(K0)).real) >= -settings.alpha:
        return None
    v = objective_value(plant, K0, settings)
    return v if np.isfinite(v) else None


def _better(settings, a: float, b: float, rtol: float) -> bool:
    """Is a strictly better than b (decay is maximised, the rest minimised)?"""
    if settings.objective == "decay":
        return a > b * (1 + rtol)
    return a < b * (1 - rtol)


def _balanced(plant: DesignPlant, settings: DesignSettings, K0: np.ndarray) -> DesignPlant:
    import scipy.linalg as sla

    s = np.abs(plant.A).max()
    Acl = plant.closed_loop(K0) / s
    a0 = settings.alpha / s if settings.objective != "decay" else 0.0
    R = _cholesky_or_identity(sla.solve_continuous_lyapunov((Acl + a0 * np.eye(plant.n)).T,
                                                           -_q_matrix(plant, settings, K0))).T  # P0 = R^T R
    Ri = np.linalg.inv(R)
    q_stab = Ri.T @ (np.eye(plant.n) if plant.q_stability is None else plant.q_stability) @ Ri
    return DesignPlant(**{**plant.__dict__, "A": R @ plant.A @ Ri, "b_u": R @ plant.b_u, "b_d": R @ plant.b_d,
                          "C_y": plant.C_y @ Ri, "c_z": plant.c_z @ Ri, "q_stability": q_stab,
                          "strain_row": None if plant.strain_row is None else plant.strain_row @ Ri})  # fmt: skip


def _solve_balanced(plant: DesignPlant, settings: DesignSettings, K0: np.ndarray) -> GainSolution:
    """One IPOPT solve (CasADi Opti) of the Lyapunov-constrained NLP from ``K0``.

    Time is scaled by s = max|A| and the Lyapunov weight by its size, so that
    P and the residuals are O(1); the objective is normalised by its value at the
    start. The returned objective is recomputed from the gains (numpy), not taken
    from the NLP."""
    n, m = plant.n, plant.C_y.shape[0]
    s = np.abs(plant.A).max()
    A, bu, bd = plant.A / s, plant.b_u / s, plant.b_d / s
    units = gain_units(plant)
    opti = ca.Opti()
    k = opti.variable(m)
    K = k * ca.DM(units)
    Acl = _closed(plant, K, A, bu)
    alpha = opti.variable() if settings.objective == "decay" else settings.alpha / s
    Lv = opti.variable(n * (n + 1) // 2)
    L = _lower(Lv, n)
    P = ca.mtimes(L, L.T)
    Ash = Acl + alpha * ca.DM.eye(n)
    opti.subject_to(_tril(ca.mtimes(Ash.T, P) + ca.mtimes(P, Ash) + _q_matrix(plant, settings, K)) == 0)
    opti.subject_to(_diag(L) >= 1e-6)
    opti.subject_to(opti.bounded(-settings.gain_max, k, settings.gain_max))
    if plant.rate_law is not None:
        # Only K > 0 (eps = -K u1_t(L)) keeps the piezo's power non-positive (physics notes, sec. 4);
        # the design model alone would also accept active gains that its truncation cannot judge.
        D, E = plant.rate_law
        opti.subject_to(np.sign(E) * (K * E - D) >= 1e-9 * abs(D))  # K = 1/(K1 E - D) > 0
    if settings.objective == "decay":
        opti.subject_to(opti.bounded(0, alpha, 1.0))
        opti.subject_to(opti.bounded(-1e3, Lv, 1e3))  # bounded P: alpha stays below the boundary
    elif plant.strain_limit is not None and settings.objective != "harmonic":
        er, ei = _strain_response(plant, K, A, bu, bd, s)
        opti.subject_to((er**2 + ei**2) / plant.strain_limit**2 <= 1)
    opti.minimize(_nlp_objective(opti, plant, settings, K, A, bu, bd, P, alpha, s, K0))
    _initial_guess(opti, plant, settings, k, Lv, K0 / units, s)
    # Frequency-domain objectives solve complex systems (MX linear solves): not expandable.
    expand = settings.objective in ("h2", "decay")
    opti.solver("ipopt", {"expand": expand, "print_time": False},
                {"print_level": 0, "max_iter": 1000, "tol": 1e-10, "sb": "yes"})  # fmt: skip
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        stats, ok, kv = sol.stats(), True, np.atleast_1d(sol.value(k))
    except RuntimeError:
        stats, ok, kv = opti.stats(), False, np.atleast_1d(opti.debug.value(k))
    elapsed = time.perf_counter() - t0
    return _solution(plant, settings, kv * units, ok, stats, elapsed)


def _solution(plant, settings, Kn, ok, stats, elapsed) -> GainSolution:
    status = stats.get("return_status", "unknown")
    finite = bool(np.all(np.isfinite(Kn)))
    decay = float(-np.max(np.linalg.eigvals(plant.closed_loop(Kn)).real)) if finite else -np.inf
    value = objective_value(plant, Kn, settings) if finite and decay > 0 else np.inf
    if ok and not (decay > 0 and np.isfinite(value)):
        ok, status = False, f"{status}; the returned gains do not stabilise the design model"
    if ok and status != "Solve_Succeeded":
        # IPOPT's "acceptable level" stops short of its tolerances (flat objectives): not an optimum.
        ok = False
    strain = abs(frequency_response(plant, Kn, plant.omega_d)[1]) if finite else np.inf
    physical = plant.physical_gains(Kn) if plant.rate_law is not None and finite else None
    return GainSolution(Kn, value, ok, status, int(stats.get("iter_count", -1)), elapsed, decay, strain,
                        settings, plant.outputs, physical)  # fmt: skip


def _cholesky_or_identity(P: np.ndarray) -> np.ndarray:
    """Cholesky factor of P, or I where P is not positive definite (the start does not
    meet the margin: the NLP then starts from an infeasible point and may say so)."""
    try:
        return np.linalg.cholesky(0.5 * (P + P.T))
    except np.linalg.LinAlgError:
        return np.eye(P.shape[0])


def _lower(v, n):
    """Lower-triangular matrix from its columns stacked (the Cholesky factor of P)."""
    cols, idx = [], 0
    for j in range(n):
        cols.append(ca.vertcat(ca.MX.zeros(j, 1), v[idx : idx + n - j]))
        idx += n - j
    return ca.horzcat(*cols)


def _tril(M):
    n = M.shape[0]
    return ca.vertcat(*[M[j:, j] for j in range(n)])


def _diag(L):
    return ca.vertcat(*[L[i, i] for i in range(L.shape[0])])


def _q_weights(plant, settings, K):
    """The H2 weight Q = c_z^T c_z + r k^T k, normalised by |c_z|^2 (works for numpy and CasADi K)."""
    r = _weight(plant, settings)
    unit = float(plant.c_z @ plant.c_z)
    k = plant.strain(K)
    if isinstance(K, np.ndarray):
        return (np.outer(plant.c_z, plant.c_z) + r * np.outer(k, k)) / unit
    return (ca.DM(np.outer(plant.c_z, plant.c_z)) + r * ca.mtimes(k.T, k)) / unit


def _q_matrix(plant, settings, K):
    """Q > 0 of the Lyapunov constraint: the H2 weights (plus a tiny I), or I (stability only)."""
    n = plant.n
    if settings.objective != "h2":
        Q = np.eye(n) if plant.q_stability is None else plant.q_stability
        return Q if isinstance(K, np.ndarray) else ca.DM(Q)
    # The weights are rank-deficient; a small I keeps P (and its Cholesky factor) well inside P > 0.
    return _q_weights(plant, settings, K) + 1e-9 * (np.eye(n) if isinstance(K, np.ndarray) else ca.DM.eye(n))


def _nlp_objective(opti, plant, settings, K, A, bu, bd, P, alpha, s, K0):
    if settings.objective == "h2":
        # With time scaled by s and Q by |c_z|^2, bd^T P bd is H2^2 times a constant.
        return ca.mtimes([ca.DM(bd).T, P, ca.DM(bd)]) / _h2_start(plant, settings, K0, bd)
    if settings.objective == "decay":
        return -alpha
    if settings.objective == "harmonic":
        zr, zi = _tip_response(plant, K, A, bu, bd, s, plant.omega_d)
        er, ei = _strain_response(plant, K, A, bu, bd, s)
        return (zr**2 + zi**2 + _weight(plant, settings) * (er**2 + ei**2)) / objective_value(plant, K0, settings)
    freqs = [plant.omega_d] if settings.objective == "amplitude" else _band_grid(plant, settings)
    ref = max(abs(frequency_response(plant, K0, w)[0]) for w in freqs) or 1.0
    z = [_tip_response(plant, K, A, bu, bd, s, w) for w in freqs]
    if settings.objective == "amplitude":
        zr, zi = z[0]
        return (zr**2 + zi**2) / ref**2
    t = opti.variable()
    for zr, zi in z:
        opti.subject_to(zr**2 + zi**2 <= t * ref**2)
    opti.set_initial(t, 1.0)
    return t


def _h2_start(plant, settings, K0, bd) -> float:
    """The NLP's h2 objective at the start, to normalise it to 1 there."""
    import scipy.linalg as sla

    Acl = plant.closed_loop(K0) / np.abs(plant.A).max()
    P0 = sla.solve_continuous_lyapunov(Acl.T, -_q_matrix(plant, settings, K0))
    return float(bd @ P0 @ bd) or 1.0


def _complex_solve(Acl, b, omega_scaled):
    n = Acl.shape[0]
    eye = ca.DM.eye(n)
    big = ca.vertcat(ca.horzcat(-Acl, -omega_scaled * eye), ca.horzcat(omega_scaled * eye, -Acl))
    xs = ca.solve(big, ca.vertcat(ca.DM(b), ca.DM.zeros(n)))
    return xs[:n], xs[n:]


def _closed(plant, K, A, bu):
    return ca.DM(A) - ca.mtimes(ca.DM(bu), ca.mtimes(K.T, ca.DM(plant.C_y)))


def _tip_response(plant, K, A, bu, bd, s, omega):
    """(Re, Im) of the tip amplitude at omega [rad/s], in the time-scaled model."""
    xr, xi = _complex_solve(_closed(plant, K, A, bu), bd, omega / s)
    c = ca.DM(plant.c_z).T
    return ca.mtimes(c, xr), ca.mtimes(c, xi)


def _strain_response(plant, K, A, bu, bd, s):
    xr, xi = _complex_solve(_closed(plant, K, A, bu), bd, plant.omega_d / s)
    k = plant.strain(K)
    return ca.mtimes(k, xr), ca.mtimes(k, xi)


def _initial_guess(opti, plant, settings, k, Lv, k0, s):
    """Start at the given gains and the Lyapunov solution there."""
    import scipy.linalg as sla

    n = plant.n
    opti.set_initial(k, k0)
    K0 = k0 * gain_units(plant)
    Acl = plant.closed_loop(K0) / s
    a0 = settings.alpha / s if settings.objective != "decay" else 0.0
    P0 = sla.solve_continuous_lyapunov((Acl + a0 * np.eye(n)).T, -_q_matrix(plant, settings, K0))
    L0 = _cholesky_or_identity(P0)
    opti.set_initial(Lv, np.concatenate([L0[j:, j] for j in range(n)]))


# ---------------------------------------------------------------------------------
# Certificate (cvxpy, independent of the NLP)
# ---------------------------------------------------------------------------------
@dataclass
class Certificate:
    """A cvxpy LMI certificate: P >= I, A^T P + P A + 2 alpha P <= 0."""

    certified: bool
    alpha: float  # the decay margin certified [1/s]
    solver: str
    status: str
    min_eig_P: float
    max_eig_lmi: float  # largest eigenvalue of A^T P + P A + 2 alpha P (<= 0 when certified)
    solve_time: float


def certify(A_cl: np.ndarray, alpha: float | None = None, solver: str = "CLARABEL") -> Certificate:
    """Certify that A_cl + alpha I is Hurwitz by an LMI feasibility problem.

    ``alpha`` None: half the eigenvalue decay rate. The LMI is solved with a
    slightly larger alpha (a tenth of the way to the decay rate) and then checked
    at ``alpha`` itself by eigenvalues, so the solver's tolerance cannot make a
    certificate: certified means P > 0 and A^T P + P A + 2 alpha P < 0 exactly."""
    import cvxpy as cp

    n = A_cl.shape[0]
    lam = np.linalg.eigvals(A_cl)
    decay = float(-np.max(lam.real))
    if alpha is None:
        alpha = 0.5 * decay if decay > 0 else 0.0
    s = np.abs(lam).max()  # time scaling: LMI entries O(1)
    As = A_cl / s
    a_solve = (alpha + 0.1 * max(decay - alpha, 0.0)) / s
    P = cp.Variable((n, n), symmetric=True)
    lmi = As.T @ P + P @ As + 2 * a_solve * P
    prob = cp.Problem(cp.Minimize(cp.trace(P) / n), [P >> np.eye(n), 0.5 * (lmi + lmi.T) << 0])
    t0 = time.perf_counter()
    try:
        prob.solve(solver=solver)
        status = prob.status
    except cp.error.SolverError as exc:
        status = f"solver error: {exc}"
    elapsed = time.perf_counter() - t0
    if P.value is None:
        return Certificate(False, alpha, solver, status, float("nan"), float("nan"), elapsed)
    Pv = 0.5 * (P.value + P.value.T)
    M = As.T @ Pv + Pv @ As + 2 * (alpha / s) * Pv
    min_p, max_m = float(np.linalg.eigvalsh(Pv).min()), float(np.linalg.eigvalsh(0.5 * (M + M.T)).max())
    ok = status in ("optimal", "optimal_inaccurate") and min_p > 0 and max_m < 0
    return Certificate(bool(ok), alpha, solver, status, min_p, max_m, elapsed)


# ---------------------------------------------------------------------------------
# Baselines
# ---------------------------------------------------------------------------------
def lqr_baseline(plant: DesignPlant, settings: DesignSettings) -> dict:
    """Full-state LQR (python-control ``lqr``) for the h2 weights: its H2 cost
    lower-bounds every static output feedback with the same weights."""
    import control

    r = _weight(plant, settings)
    Q = np.outer(plant.c_z, plant.c_z)
    K, P, _ = control.lqr(plant.A, plant.b_u[:, None], Q, np.array([[r]]))
    K = np.asarray(K).ravel()
    full = _with_outputs(plant, np.eye(plant.n), ())
    return {
        "K": K,
        "h2_cost": h2_cost(full, K, r),
        "riccati_cost": float(plant.b_d @ np.asarray(P) @ plant.b_d),
        "amplitude": abs(frequency_response(full, K, plant.omega_d)[0]),
        "decay_rate": float(-np.max(np.linalg.eigvals(full.closed_loop(K)).real)),
    }


def lqg_baseline(plant: DesignPlant, settings: DesignSettings, sensor_noise: float = 0.01) -> dict:
    """LQG (python-control ``lqr`` + ``lqe``) measuring only the tip displacement:
    the dynamic output feedback bound for the h2 weights. Process noise enters as
    the load (unit intensity); the sensor noise's standard deviation is
    ``sensor_noise`` times the static tip response to the design load. Returns the
    h2 cost of [w(L); sqrt(r) eps] from a load impulse (sensor noise off)."""
    import control
    import scipy.linalg as sla

    r = _weight(plant, settings)
    K = np.asarray(lqr_baseline(plant, settings)["K"])
    static = abs(plant.c_z @ np.linalg.solve(-plant.A, plant.b_d))
    L, _, _ = control.lqe(plant.A, plant.b_d[:, None], plant.c_z[None, :], np.eye(1),
                          np.array([[(sensor_noise * static) ** 2]]))  # fmt: skip
    L = np.asarray(L).ravel()
    A, bu, cz = plant.A, plant.b_u, plant.c_z
    # States [x, x_hat]: x' = A x - bu K x_hat; x_hat' = A x_hat + bu u + L (cz x - cz x_hat).
    Acl = np.block([[A, -np.outer(bu, K)], [np.outer(L, cz), A - np.outer(bu, K) - np.outer(L, cz)]])
    Cz = np.r_[cz, np.zeros(plant.n)]
    Cu = np.r_[np.zeros(plant.n), K]
    P = sla.solve_continuous_lyapunov(Acl.T, -(np.outer(Cz, Cz) + r * np.outer(Cu, Cu)))
    b = np.r_[plant.b_d, np.zeros(plant.n)]
    return {"K": K, "L": L, "h2_cost": float(b @ P @ b), "sensor_noise": sensor_noise,
            "decay_rate": float(-np.max(np.linalg.eigvals(Acl).real))}  # fmt: skip


# ---------------------------------------------------------------------------------
# Check by the independent simulator (full-order model, numpy/scipy only)
# ---------------------------------------------------------------------------------
@dataclass
class SimulationCheck:
    """The objective recomputed from time responses of the full model."""

    value: float
    relative_error: float
    method: str


def simulation_plant(plant: DesignPlant):
    """The design model as a simulator :class:`acld_opt.simulate.Plant` (plain matrices;
    coordinates and energies through the reduction's map back to the full state)."""
    from . import simulate as sim

    red, ss = plant.reduced, plant.ss
    full = sim.Plant.from_state_space(ss)
    T_inv = np.real(red.T_inv)
    maps = {name: (np.atleast_2d(C), np.atleast_2d(D), np.zeros_like(np.atleast_2d(D)))
            for name, (C, D) in red.outputs.items()}  # fmt: skip
    for name in plant.outputs if plant.rate_law is not None else ():
        C, D, E = ss.output(name)  # the rate output keeps its D and E: the simulator closes it exactly
        maps[name] = (np.atleast_2d(np.real(C @ T_inv)), np.atleast_2d(D), np.atleast_2d(E))
    return sim.Plant(
        A=red.A, B=red.B, inputs=tuple(red.inputs), output_maps=maps,
        Px=full.Px @ T_inv, Pu=full.Pu, Vx=full.Vx @ T_inv, Vu=full.Vu, Vdu=full.Vdu,
        M=full.M, K_ext=full.K_ext, K_bend=full.K_bend, K_shear=full.K_shear, C=full.C, Bq=full.Bq,
        n_second_order=red.n_states, state_coordinates=np.arange(red.n_states), length=full.length,
        name=f"{full.name} (design model, {len(red.frequencies_hz)} modes)",
    )  # fmt: skip


def simulated_objective(plant: DesignPlant, sol: GainSolution, *, points_per_period: int = 200) -> SimulationCheck:
    """Recompute ``sol``'s objective from time responses of the design model in the
    simulator: amplitude and peak from the last period of a harmonic run, h2 from
    the impulse response integrated in time, decay from the slope of log |z|^2 of
    a free decay. (The full model's objective is :func:`full_model_objective`.)"""
    from scipy.integrate import simpson

    from . import simulate as sim

    if sol.settings.law == "state":
        raise ValueError("simulated_objective: full-state gains act on the design model's states only")
    model = simulation_plant(plant)
    u_name = plant.ss.inputs[0]
    laws = [sim.proportional(name, k, u_name) for name, k in sol.gains().items()]
    obj = sol.settings.objective
    settle = 8.0 / sol.decay_rate  # the slowest kept transient down by e^-8
    fine = 2 * np.pi / (100 * _fastest_kept(plant))
    if obj in ("amplitude", "peak", "harmonic"):
        omega = plant.omega_d if obj != "peak" else _peak_frequency(plant, sol)
        period = 2 * np.pi / omega
        n_periods = int(np.ceil(2 * settle / period)) + 1
        run = sim.simulate(model, laws, sim.harmonic(plant.load_input, plant.load_amplitude, omega),
                           t_end=n_periods * period, dt=period / points_per_period)  # fmt: skip
        last = run.t >= run.t[-1] - period * (1 + 1e-9)
        value = float(np.abs(run.outputs["tip_displacement"][last]).max())
        if obj == "harmonic":
            value = value**2 + _weight(plant, sol.settings) * float(np.abs(run.input(u_name)[last]).max()) ** 2
        method = f"max |w(L)| (and |eps|) over the last of {n_periods} periods, {points_per_period} samples per period"
    elif obj == "h2":
        run = sim.simulate(model, laws, sim.impulse(plant.load_input, plant.load_amplitude),
                           t_end=2 * settle, dt=fine)  # fmt: skip
        integrand = run.outputs["tip_displacement"] ** 2 + _weight(plant, sol.settings) * run.input(u_name) ** 2
        value = float(simpson(integrand, x=run.t))
        method = f"Simpson quadrature of z^2 + r eps^2 after an impulse in the load, dt = {fine:.3g} s"
    else:
        # The decay rate is that of the slowest closed-loop mode: follow its modal
        # coordinate (left eigenvector) along the simulated free decay and fit log |eta|.
        lam, W = np.linalg.eig(plant.closed_loop(sol.K).T)
        j = int(np.argmax(lam.real))
        run = sim.simulate(model, laws, sim.initial_state(np.ones(model.n_states)), t_end=2 * settle, dt=fine)
        states = run.states if plant.rate_law is None else np.column_stack([run.states, run.input(u_name)])
        eta = states @ W[:, j]
        keep = np.abs(eta) > 1e-200
        value = float(-np.polyfit(run.t[keep], np.log(np.abs(eta[keep])), 1)[0])
        method = "slope of log |eta| of the slowest mode's coordinate along a simulated free decay"
    return SimulationCheck(value, abs(value - sol.objective) / abs(sol.objective), method)


def full_model_check(plant: DesignPlant, sol: GainSolution) -> dict:
    """The design's gains on the full-order model: closed-loop decay rate (eigenvalues;
    spillover into the modes the design model left out shows here) and, for the
    frequency-domain objectives, their value."""
    ss = plant.ss
    if sol.settings.law == "state":
        return {"decay_rate": None, "objective": None}
    gains = sol.gains()
    C = sum(k * ss.output(name)[0] for name, k in gains.items())
    D = sum(k * ss.output(name)[1][0] for name, k in gains.items())
    E = sum(k * ss.output(name)[2][0] for name, k in gains.items())
    if E != 0:  # the strain is a state: K E eps' = -(1 + K D) eps - K C x (gains folded into C, D, E)
        Acl = np.block([[ss.A, ss.B[:, :1]], [-(C / E)[None, :], np.array([[-(1 + D) / E]])]])
    else:
        Acl = ss.A - np.outer(ss.B[:, 0], C / (1 + D))
    decay = float(-np.max(np.linalg.eigvals(Acl).real))
    value = None
    if sol.settings.objective == "amplitude":
        cz, _, _ = ss.output("tip_displacement")
        b = np.r_[ss.B[:, 1], np.zeros(Acl.shape[0] - ss.n_states)] * plant.load_amplitude
        x = np.linalg.solve(1j * plant.omega_d * np.eye(Acl.shape[0]) - Acl, b)
        value = float(abs(cz @ x[: ss.n_states]))
    return {"decay_rate": decay, "objective": value}


def _fastest_kept(plant: DesignPlant) -> float:
    """Highest kept oscillation frequency [rad/s]: what the samples must resolve in z."""
    lam = np.linalg.eigvals(plant.A)
    return float(np.abs(lam.imag).max())


def _peak_frequency(plant: DesignPlant, sol: GainSolution) -> float:
    grid = _band_grid(plant, sol.settings, 400)
    amps = [abs(frequency_response(plant, sol.K, w)[0]) for w in grid]
    from scipy.optimize import minimize_scalar

    i = int(np.argmax(amps))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    return float(minimize_scalar(lambda w: -abs(frequency_response(plant, sol.K, w)[0]), bounds=(lo, hi),
                                 method="bounded", options={"xatol": 1e-10 * hi}).x)  # fmt: skip


# ---------------------------------------------------------------------------------
# The main job: design, certify, check, compare
# ---------------------------------------------------------------------------------
PLOT_FILES = ("frequency_response.png", "time_response.png", "stability_margin.png")


@dataclass
class DesignReport:
    """Everything ``acld-opt design`` reports."""

    problem: str
    settings: DesignSettings
    solution: GainSolution
    certificate: Certificate
    simulation: SimulationCheck | None
    full_model: dict
    lqr: dict
    lqg: dict
    collocation_bound: float | None
    collocation_note: str
    thesis_scheme_kg_opt: float
    thesis_label: str
    plots: list[str]

    def to_dict(self) -> dict:
        s = self.solution
        return {
            "problem": self.problem,
            "objective_name": self.settings.objective, "law": self.settings.law,
            "gains": s.gains(), "objective": _finite(s.objective), "success": s.success, "status": s.status,
            "iterations": s.iterations, "solve_time_s": s.solve_time,
            "certified": self.certificate.certified, "decay_margin": self.certificate.alpha,
            "decay_rate": s.decay_rate, "strain_amplitude": _finite(s.strain_amplitude),
            "simulated_objective": None if self.simulation is None else self.simulation.value,
            "simulation_relative_error": None if self.simulation is None else self.simulation.relative_error,
            "full_model_decay_rate": self.full_model.get("decay_rate"),
            "lqr_objective": self.lqr.get("h2_cost") if self.settings.objective == "h2" else None,
            "lqg_objective": self.lqg.get("h2_cost") if self.settings.objective == "h2" else None,
            "collocation_bound": self.collocation_bound,
            "efficiency": (None if self.collocation_bound is None or not np.isfinite(s.objective)
                           else self.collocation_bound / s.objective),
            "thesis_scheme_kg_opt": self.thesis_scheme_kg_opt,
            "thesis_scheme_label": self.thesis_label,
            "plots": self.plots,
        }  # fmt: skip

    def text(self) -> str:
        s, c = self.solution, self.certificate
        d = self.to_dict()
        lines = [
            f"{self.problem}: {self.settings.objective} objective, {self.settings.law} feedback (eps = -K y),"
            f" design model with {self.settings.n_modes} modes",
            "  gains: " + ", ".join(f"K[{k}] = {v:.6g}" for k, v in s.gains().items()),
            f"  objective {s.objective:.6g} ({'solved' if s.success else 'FAILED'}: {s.status},"
            f" {s.iterations} iterations, {s.solve_time:.2f} s); decay rate {s.decay_rate:.4g} 1/s",
            f"  certificate (cvxpy LMI, {c.solver}): {'yes' if c.certified else 'NO'}, margin alpha = {c.alpha:.4g} 1/s",
        ]
        if self.simulation is not None:
            lines.append(f"  simulator: {self.simulation.value:.6g} (relative difference {self.simulation.relative_error:.1e};"
                         f" {self.simulation.method})")
        fm = self.full_model.get("decay_rate")
        if fm is not None:
            lines.append(f"  full-order model ({self.solution.settings.n_modes} design modes vs all): decay rate {fm:.4g} 1/s"
                         + ("" if fm > 0 else "  UNSTABLE: spillover"))
        if self.settings.objective == "h2":
            lines.append(f"  LQR (full state, python-control): {self.lqr['h2_cost']:.6g};"
                         f" LQG (tip displacement measured, {100 * self.lqg['sensor_noise']:g}% sensor noise):"
                         f" {self.lqg['h2_cost']:.6g}")
        if self.collocation_bound is not None:
            lines.append(f"  collocation bound: {self.collocation_bound:.6g} (efficiency {d['efficiency']:.3f}; {self.collocation_note})")
        else:
            lines.append(f"  collocation bound: {self.collocation_note}")
        lines.append(f"  thesis scheme optimum Kg_opt = {self.thesis_scheme_kg_opt:.4f} ({self.thesis_label});"
                     f" continuous-time design: " + ", ".join(f"|K[{k}]| = {abs(v):.4g}" for k, v in s.gains().items()))
        for p in self.plots:
            lines.append(f"  wrote {p}")
        return "\n".join(lines)


def _finite(v):
    return float(v) if v is not None and np.isfinite(v) else None


def collocation_bound(plant: DesignPlant, settings: DesignSettings, periods: float = 10.0,
                      intervals: int = 400) -> tuple[float | None, str]:  # fmt: skip
    """The h2 task as optimal control: the least integral of z^2 + r eps^2 over
    [0, T] from the state an impulse of the load leaves (x0 = b_d), over all open-loop
    inputs (direct collocation, :mod:`acld_opt.collocation`). Every feedback law's h2
    cost is at least this (its cost over [0, T] already is). Returns (bound, note)."""
    from . import collocation as col

    if settings.objective != "h2":
        return None, "only for the h2 objective (the same task as open-loop optimal control)"
    T = periods * 2 * np.pi / plant.first_frequency
    ocp = col.OptimalControlProblem(A=plant.A, B=plant.b_u, C=plant.c_z, x0=plant.b_d,
                                    control="strain", output="tip_displacement")  # fmt: skip
    cs = col.CollocationSettings(horizon=T, r=_weight(plant, settings), intervals=intervals)
    sol = col.DirectCollocation(ocp, cs).build().solve()
    if not sol.success:
        return None, f"collocation failed: {sol.status}"
    return float(sol.cost), f"horizon {T:.4g} s ({periods:g} periods of mode 1), {intervals} intervals, degree {cs.degree}"


def design_report(problem: Problem, settings: DesignSettings, progress=None, plots: str | None = None) -> DesignReport:
    """Design, certify, simulate, compare; ``progress(message)`` is called per step."""
    from .thesis import LABEL, scheme_optimum

    say = progress or (lambda _m: None)
    say("building the model and the design model")
    plant = design_plant(problem, settings)
    say(f"optimising the gains ({settings.objective}, {settings.law}) with IPOPT")
    sol = optimise_gains(plant, settings)
    say("certifying with an LMI (cvxpy)")
    cert = certify(plant.closed_loop(sol.K)) if np.all(np.isfinite(sol.K)) else Certificate(
        False, 0.0, "CLARABEL", "not attempted: no finite gains", float("nan"), float("nan"), 0.0)
    sim = None
    if sol.success and settings.law != "state":
        say("checking the objective with the simulator")
        sim = simulated_objective(plant, sol)
    full = full_model_check(plant, sol)
    base = plant.base or plant  # baselines act on the strain itself
    lqr, lqg = lqr_baseline(base, settings), lqg_baseline(base, settings)
    say("collocation bound")
    bound, note = collocation_bound(base, settings)
    say("thesis scheme optimum (reproduction)")
    kg_opt = scheme_optimum()[0]
    written = write_plots(plant, sol, plots) if plots else []
    return DesignReport(problem.name, settings, sol, cert, sim, full, lqr, lqg, bound, note, kg_opt, LABEL, written)


def write_plots(plant: DesignPlant, sol: GainSolution, directory: str) -> list[str]:
    """Frequency response open vs closed loop, impulse time response, stability margin
    against a gain scale; PNGs in ``directory`` (refuses to overwrite)."""
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in PLOT_FILES]
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        raise FileExistsError(f"--plots: {', '.join(existing)} exist; choose an empty directory")
    w = np.geomspace(min(0.5 * plant.omega_d, 0.1 * plant.first_frequency), 20 * plant.first_frequency, 600)
    zero = np.zeros_like(sol.K)
    fig, ax = plt.subplots()
    for K, label in ((zero, "open loop"), (sol.K, "closed loop")):
        ax.loglog(w, [abs(frequency_response(plant, K, x)[0]) for x in w], label=label)
    ax.axvline(plant.omega_d, color="k", ls=":", label="excitation")
    ax.set_xlabel("omega [rad/s]"), ax.set_ylabel("|w(L)| [m]"), ax.legend()
    fig.savefig(paths[0], dpi=110), plt.close(fig)
    fig, ax = plt.subplots()
    t = np.linspace(0, 10 / max(sol.decay_rate, 1e-9), 2000)
    import scipy.linalg as sla

    for K, label in ((zero, "open loop"), (sol.K, "closed loop")):
        step = sla.expm(plant.closed_loop(K) * (t[1] - t[0]))
        x, z = plant.b_d.copy(), []
        for _ in t:
            z.append(plant.c_z @ x)
            x = step @ x
        ax.plot(t, z, label=label)
    ax.set_xlabel("t [s]"), ax.set_ylabel("w(L) after a load impulse [m]"), ax.legend()
    fig.savefig(paths[1], dpi=110), plt.close(fig)
    fig, ax = plt.subplots()
    scales = np.linspace(0, 3, 301)
    ax.plot(scales, [-np.max(np.linalg.eigvals(plant.closed_loop(a * sol.K)).real) for a in scales])
    ax.axhline(0, color="k", lw=0.5), ax.axvline(1, color="r", ls=":", label="design")
    ax.set_xlabel("gain / designed gain"), ax.set_ylabel("decay rate [1/s]"), ax.legend()
    fig.savefig(paths[2], dpi=110), plt.close(fig)
    return [str(p) for p in paths]
