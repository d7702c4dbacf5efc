"""Static feedback with a gain matrix: several inputs (one strain per ACLD patch) and several
outputs (the ``[[sensor]]`` signals).

The loop is u = -g K_dir y on a state space x' = A x + B u, y = C x + D u, with K_dir the gain
direction (inputs x outputs) and g >= 0 the scalar gain along it. Closing it gives

    A_cl(g) = A - g B K_dir (I + g D K_dir)^-1 C

(D = 0 for displacement and velocity sensors on the strain inputs). An output that responds to
the input's rate (E != 0, e.g. u1_t(L)) is refused: its loop makes the inputs states
(:mod:`acld_opt.analysis.stability` does that for one input).

Critical gains along a direction (:func:`critical_gains`): :func:`acld_opt.analysis.stability.critical_gains`
solves 1 + sigma K G(i omega) = 0 on a scalar transfer function, which a full gain matrix does not
have (det(I + g K_dir G(i omega)) = 0 instead), so here the count of right-half-plane eigenvalues is
scanned over a log grid of g and every change of the count is bisected to adjacent floating-point
gains; the crossing eigenvalue then sits on the imaginary axis to the rounding of the eigenvalues.
Two crossings inside one grid cell (a mode that leaves and re-enters the left half plane between
two grid gains) cancel and are not seen: raise ``points_per_decade`` to resolve them.

Controllability per input (:func:`controllability_table`): :func:`acld_opt.analysis.controllability.controllability`
for each input against one output, tabulated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..problem.schema import ProblemError
from .controllability import WEAK, ControllabilityReport, controllability
from .stability import ON_AXIS, CriticalGain, classify_eigenvalues

#: Relative width below which a bisected crossing is resolved (a few ulps of the gain).
BISECT_RTOL = 4 * np.finfo(float).eps


@dataclass
class GainMatrixLoop:
    """u = -g K_dir y on x' = A x + B u, y = C x + D u.

    Attributes
    ----------
    A : ndarray, (n, n)
        State matrix [1/s].
    B : ndarray, (n, n_u)
        Columns of the fed-back inputs (e.g. strain_1, strain_2 [-]).
    C, D : ndarray, (n_y, n), (n_y, n_u)
        Rows of the measured outputs (their own units: m, m/s, rad, rad/s).
    inputs, outputs : tuple of str
    direction : ndarray, (n_u, n_y)
        K_dir [input unit per output unit]; g K_dir is the gain matrix.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    direction: np.ndarray
    _eig_cache: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    def closed_loop_matrix(self, gain: float) -> np.ndarray:
        """A_cl(g) = A - g B K (I + g D K)^-1 C [1/s]; refuses a gain where I + g D K is singular."""
        gK = gain * self.direction
        if not np.any(self.D):
            return self.A - self.B @ gK @ self.C
        M = np.eye(len(self.inputs)) + gK @ self.D
        if np.linalg.cond(M) > 1e12:
            raise ValueError(f"gain: I + g D K is singular at g = {gain:g} (the loop is not well posed there)")
        return self.A - self.B @ np.linalg.solve(M, gK @ self.C)

    def eigenvalues(self, gain: float) -> np.ndarray:
        """Closed-loop eigenvalues at ``gain`` [1/s]."""
        return np.linalg.eigvals(self.closed_loop_matrix(gain))

    @property
    def open_loop_eigenvalues(self) -> np.ndarray:
        if self._eig_cache is None:
            self._eig_cache = np.linalg.eigvals(self.A)
        return self._eig_cache


def gain_matrix_loop(ss, inputs, outputs, direction) -> GainMatrixLoop:
    """The loop u = -g K_dir y of ``inputs`` and ``outputs`` of a state space.

    Parameters
    ----------
    ss : StateSpaceModel or ReducedModel
        Its ``output(name)`` gives (C, D, E) or (C, D); ``inputs`` names its columns.
    inputs, outputs : sequence of str
        Fed-back inputs and measured outputs (e.g. ``("strain_1", "strain_2")``, ``("tip_w", "tip_v")``).
    direction : array_like, (len(inputs), len(outputs))
        K_dir; rows follow ``inputs``, columns ``outputs``.
    """
    inputs, outputs = _names(inputs, "inputs"), _names(outputs, "outputs")
    for name in inputs:
        if name not in ss.inputs:
            raise ValueError(f"inputs: {name!r} is not an input of this model {tuple(ss.inputs)}")
    K = np.asarray(direction, dtype=float)
    if K.shape != (len(inputs), len(outputs)):
        raise ValueError(f"direction: must be {len(inputs)} x {len(outputs)} (inputs x outputs), got shape {K.shape}")
    if not np.all(np.isfinite(K)) or not np.any(K):
        raise ValueError("direction: must be finite and not all zero")
    cols = [list(ss.inputs).index(n) for n in inputs]
    rows_C, rows_D = [], []
    for name in outputs:
        out = ss.output(name)
        C, D = np.atleast_2d(np.real(out[0])), np.atleast_2d(out[1])
        if len(out) > 2 and np.any(np.abs(out[2]) > 1e-12 * max(1.0, np.abs(C).max())):
            raise ValueError(f"outputs: {name!r} responds to the input's rate (E != 0); a static gain matrix on it"
                             " makes the inputs states (use acld_opt.analysis.stability for one input)")  # fmt: skip
        rows_C.append(C[0])
        rows_D.append(D[0, cols])
    return GainMatrixLoop(np.asarray(ss.A, dtype=float), np.asarray(ss.B, dtype=float)[:, cols],
                          np.vstack(rows_C), np.vstack(rows_D), inputs, outputs, K)  # fmt: skip


def _names(x, what: str) -> tuple[str, ...]:
    names = (x,) if isinstance(x, str) else tuple(x)
    if not names:
        raise ValueError(f"{what}: give at least one name")
    return names


@dataclass
class MimoStability:
    """Crossings of the imaginary axis along g K_dir for 0 < g <= ``gain_max``.

    ``stable_up_to`` is the first destabilising gain (``gain_max`` if none); ``open_loop`` is
    ``"stable"`` or ``"unstable"``; each crossing's ``frequency_rad_s`` is |Im lambda| of the
    eigenvalue on the axis, ``type`` ``"divergence"`` (a real eigenvalue through 0) or ``"flutter"``.
    ``stable_intervals`` are the (low, high) ranges of g with no right-half-plane eigenvalue: a
    design at g = 1 may sit in a window beyond ``stable_up_to``."""

    direction: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    critical_gains: list[CriticalGain]
    stable_up_to: float
    gain_max: float
    open_loop: str
    stable_intervals: list[tuple[float, float]]

    def to_dict(self) -> dict:
        return {"direction": self.direction.tolist(), "inputs": list(self.inputs), "outputs": list(self.outputs),
                "critical_gains": [c.to_dict() for c in self.critical_gains], "stable_up_to": self.stable_up_to,
                "gain_max": self.gain_max, "open_loop": self.open_loop,
                "stable_intervals": [list(iv) for iv in self.stable_intervals]}  # fmt: skip


def right_half_count(lam: np.ndarray) -> int:
    """Eigenvalues in Re > 0 [count]."""
    return int(np.sum(np.asarray(lam).real > 0))


def critical_gains(loop: GainMatrixLoop, gain_max: float, gain_min: float | None = None,
                   points_per_decade: int = 100) -> MimoStability:  # fmt: skip
    """Every gain g in (0, ``gain_max``] where A_cl(g) gains or loses a right-half-plane eigenvalue.

    Parameters
    ----------
    loop : GainMatrixLoop
    gain_max : float
        Largest g scanned [units of the direction's gains].
    gain_min : float, optional
        Smallest nonzero g of the log grid; default ``gain_max`` * 1e-8.
    points_per_decade : int
        Grid density; crossings closer than a grid cell may pair up and cancel (module docstring).
    """
    if not (np.isfinite(gain_max) and gain_max > 0):
        raise ValueError(f"gain_max: must be a finite number > 0, got {gain_max!r}")
    gain_min = gain_max * 1e-8 if gain_min is None else gain_min
    if not 0 < gain_min < gain_max:
        raise ValueError(f"gain_min: must lie in (0, gain_max = {gain_max:g}), got {gain_min!r}")
    if not (isinstance(points_per_decade, int) and points_per_decade >= 2):
        raise ValueError(f"points_per_decade: must be a whole number >= 2, got {points_per_decade!r}")
    open_loop = classify_eigenvalues(loop.open_loop_eigenvalues)
    if open_loop == "marginally stable":
        raise ProblemError("open loop marginally stable: undamped modes on the imaginary axis (no loss: [core]"
                           " loss_factor = 0); crossings are not isolated there; give the core a loss factor > 0")  # fmt: skip
    decades = np.log10(gain_max / gain_min)
    grid = np.r_[0.0, np.logspace(np.log10(gain_min), np.log10(gain_max), max(2, int(np.ceil(decades * points_per_decade)) + 1))]
    counts = [right_half_count(loop.eigenvalues(g)) for g in grid]
    found, after = [], [counts[0]]
    for i in np.flatnonzero(np.diff(counts)):
        for c, n in _crossings_in(loop, grid[i], grid[i + 1], counts[i], counts[i + 1]):
            found.append(c)
            after.append(n)
    first = next((c.gain for c in found if c.destabilising), None)
    edges = [0.0] + [c.gain for c in found] + [gain_max]
    windows = [(float(lo), float(hi)) for lo, hi, k in zip(edges, edges[1:], after) if k == 0]
    return MimoStability(loop.direction, loop.inputs, loop.outputs, found, first if first is not None else gain_max,
                         gain_max, open_loop, windows)  # fmt: skip


def _crossings_in(loop: GainMatrixLoop, lo: float, hi: float, count_lo: int, count_hi: int):
    """Every crossing of one grid cell whose count changes from ``count_lo`` to ``count_hi``: bisect
    to the first change out of the current count, then go on from there until the count is the
    cell's end count (a divergence and a flutter a fraction of a percent apart are both found).
    Yields (CriticalGain, count just past it)."""
    for _ in range(2 * loop.n_states + 2):  # at most one crossing per eigenvalue, and a bit
        if count_lo == count_hi:
            return
        crossing, count_lo = _bisect(loop, lo, hi, count_lo)
        lo = crossing.gain
        yield crossing, count_lo


def _bisect(loop: GainMatrixLoop, lo: float, hi: float, count_lo: int) -> tuple[CriticalGain, int]:
    """Bisect a change of the right-half-plane count to adjacent gains; the crossing eigenvalue is
    the one nearest the imaginary axis there (relative to its modulus). Returns the crossing and
    the count just past it."""
    while hi - lo > BISECT_RTOL * hi:
        mid = 0.5 * (lo + hi)
        if right_half_count(loop.eigenvalues(mid)) == count_lo:
            lo = mid
        else:
            hi = mid
    lam = loop.eigenvalues(hi)
    count_hi = right_half_count(lam)
    scale = np.abs(loop.open_loop_eigenvalues).max()
    j = int(np.argmin(np.abs(lam.real) / np.maximum(np.abs(lam), ON_AXIS * scale)))
    kind = "divergence" if abs(lam[j].imag) <= ON_AXIS * scale else "flutter"
    freq = float(abs(lam[j].imag)) if kind == "flutter" else 0.0
    return CriticalGain(float(hi), kind, freq, bool(count_hi > count_lo)), count_hi


def max_real_part(loop: GainMatrixLoop, gains) -> np.ndarray:
    """Largest real part of the closed-loop eigenvalues at each gain [1/s]."""
    return np.array([loop.eigenvalues(g).real.max() for g in np.atleast_1d(gains)])


# ---------------------------------------------------------------------------------
# Controllability per input
# ---------------------------------------------------------------------------------
def controllability_table(ss, inputs=None, output: str | None = None) -> dict[str, ControllabilityReport]:
    """:func:`acld_opt.analysis.controllability.controllability` of each input (default: every
    strain or voltage input of ``ss``) observed from ``output`` (default: the first ``[[sensor]]``,
    else ``sensor_displacement``), keyed by input name."""
    if inputs is None:
        inputs = [n for n in ss.inputs if n.startswith(("strain", "voltage"))] or list(ss.inputs)
    if output is None:
        sensors = ss.model.problem.sensors
        output = sensors[0].name if sensors else "sensor_displacement"
    return {name: controllability(ss, name, output) for name in _names(inputs, "inputs")}


def controllability_rows(table: dict[str, ControllabilityReport], modes: int = 4) -> list[dict]:
    """One row per input: Gramian rank out of n, PBH measure of the first ``modes`` modes,
    weakly controllable modes (1-based, below :data:`acld_opt.analysis.controllability.WEAK`
    of the best mode)."""
    rows = []
    for name, rep in table.items():
        m = rep.modes
        rows.append({"input": name, "output": rep.output, "gramian_rank": rep.kalman_rank, "n_states": rep.n_states,
                     "pbh": m.pbh_controllability[:modes].tolist(), "weak_modes": (m.weak(WEAK) + 1).tolist()})  # fmt: skip
    return rows
