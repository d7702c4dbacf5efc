"""First-order time-domain form of the Ritz model (Kelvin-Voigt core).

Second-order equations M q'' + C q' + K q = B u with massless axial
coordinates are a descriptor system. It is reduced exactly, with no fudge:

* coordinates with inertia (a) stay second order;
* massless coordinates touched by the core damping (c: the slip) become
  first-order states, since C is positive semidefinite and c is where it acts;
* the remaining massless coordinates (d: the axial field of the layers,
  untouched by damping) obey statics and are condensed out.

State x = [a, a', c]. The maps q = Px x + Pu u and q' = Vx x + Vu u + Vdu u'
recover every coordinate, so any output linear in q, q' has C, D and, where a
condensed coordinate responds to the input at once, a term E u' (e.g. the
constraining layer's tip velocity u1_t(L) under a strain rate).

Outputs ``tip_*`` are at x = L (identically zero where x = L is a support);
``sensor_displacement`` and ``sensor_velocity`` are w and w_t at the problem's
sensor position (``[beam] sensor_position``; default the tip on a clamped-free
beam, where they equal ``tip_displacement`` and ``tip_velocity``, and midspan
otherwise): the measured signal of feedback on every support.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..problem.schema import ProblemError
from .model import BeamModel

OUTPUTS = (
    "tip_displacement", "tip_velocity", "tip_slope", "tip_slope_rate",
    "u1_tip", "u1_tip_rate", "sensor_displacement", "sensor_velocity",
)  # fmt: skip
# Relative size below which an input column or output row is zero to round-off.
ZERO_SIGNAL = 1e-10


@dataclass
class StateSpaceModel:
    """x' = A x + B u, y = C x + D u + E u'.

    Attributes
    ----------
    A, B : ndarray
        State matrix [1/s] and input matrix, inputs named by ``inputs``.
    Px, Pu, Vx, Vu, Vdu : ndarray
        Recovery of the coordinates q and rates q' of the Ritz model.
    model : BeamModel
    inputs : tuple of str
    """

    A: np.ndarray
    B: np.ndarray
    Px: np.ndarray
    Pu: np.ndarray
    Vx: np.ndarray
    Vu: np.ndarray
    Vdu: np.ndarray
    model: BeamModel = field(repr=False)
    inputs: tuple[str, ...]
    n_second_order: int

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    # -- outputs -----------------------------------------------------------------
    def _output_spec(self, name: str, x_position: float | None) -> tuple[str, int, bool, float]:
        """(field, x-derivative, rate?, x [m]) of a named output."""
        m = self.model
        L = m.params["L"]
        if name in ("w", "w_t"):
            if x_position is None:
                raise ValueError(f"output {name!r}: needs x_position (m)")
            return "w", 0, name == "w_t", x_position
        spec = {
            "tip_displacement": ("w", 0, False), "tip_velocity": ("w", 0, True),
            "tip_slope": ("w", 1, False), "tip_slope_rate": ("w", 1, True),
            "u1_tip": ("u1", 0, False), "u1_tip_rate": ("u1", 0, True),
            "sensor_displacement": ("w", 0, False), "sensor_velocity": ("w", 0, True),
        }  # fmt: skip
        sensors = {se.name: se for se in m.problem.sensors}
        if name in sensors:  # a [[sensor]]: w, w_t, w_x or w_xt at its position
            se = sensors[name]
            der, rate = {"displacement": (0, False), "velocity": (0, True), "slope": (1, False),
                         "slope_rate": (1, True)}[se.quantity]  # fmt: skip
            return "w", der, rate, se.position
        if name not in spec:
            raise ValueError(f"output: unknown {name!r} (choose from {OUTPUTS + ('w', 'w_t') + tuple(sensors)})")
        fieldname, der, rate = spec[name]
        if fieldname == "u1" and m.piecewise:
            raise ValueError(f"output {name!r}: a [[patch]] beam has one constraining layer per patch")
        if fieldname == "u1" and "s" not in m.fields:
            raise ValueError(f"output {name!r}: this beam has no constraining layer")
        return fieldname, der, rate, (m.sensor_position if name.startswith("sensor_") else L)

    def output_rows(self, name: str, x_position: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(row of q, row of q') giving a named output, or w / w_t at ``x_position`` [m]."""
        if name.startswith("elongation"):
            return self._elongation_rows(name)
        fieldname, der, rate, x = self._output_spec(name, x_position)
        r = self.model.field_rows(fieldname, x, der)[0]
        zero = np.zeros_like(r)
        return (zero, r) if rate else (r, zero)

    def _elongation_rows(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """``elongation_k`` = u1(end_k) - u1(start_k), patch k's constraining layer's elongation [m], and
        ``elongation_rate_k`` its rate: the outputs collocated with ``strain_k`` (whose generalised
        force is b E1 h1 times the elongation's row), so u = -K y with K > 0 only removes energy."""
        m = self.model
        base, _, k = name.rpartition("_")
        if base not in ("elongation", "elongation_rate") or not k.isdigit() or not m.piecewise \
                or not 1 <= int(k) <= m.layout.n_patches:  # fmt: skip
            raise ValueError(f"output {name!r}: elongation_k / elongation_rate_k name a patch k of a [[patch]] beam")
        nodes = m.symbolic.node_positions(m.params)
        js = m.layout.patch_segments(int(k) - 1)  # more than one where a load or sensor point cuts the patch
        rows = m.field_rows(f"u1_{k}", [nodes[js[-1] + 1], nodes[js[0]]])
        r = rows[0] - rows[1]
        zero = np.zeros_like(r)
        return (zero, r) if base == "elongation_rate" else (r, zero)

    def output_is_zero(self, name: str, x_position: float | None = None) -> bool:
        """Is the output identically zero (its row zero to round-off against the same
        field and derivative elsewhere on the beam)? E.g. w(L) of a pinned-pinned beam."""
        if name.startswith("elongation"):
            r = np.concatenate(self._elongation_rows(name))
            return bool(np.abs(r).max() == 0.0)
        fieldname, der, _, x = self._output_spec(name, x_position)
        m = self.model
        row = m.field_rows(fieldname, x, der)[0]
        scale = np.abs(m.field_rows(fieldname, np.linspace(0.0, m.params["L"], 41), der)).max()
        return bool(np.abs(row).max() <= ZERO_SIGNAL * scale)

    def input_is_zero(self, name: str) -> bool:
        """Has the input no authority (its column of generalised forces zero to round-off)?
        E.g. the strain on a beam without a constraining layer, a tip force where x = L is a
        support. The scale is the column the same input would have on the base layer alone
        (strain: a layer as stiff axially as the base; loads: the basis at its largest)."""
        m = self.model
        col = m.input_matrix((name,))[:, 0]
        L, b = m.params["L"], m.params["b"]
        grid = np.linspace(0.0, L, 41)
        w_scale = np.abs(m.field_rows("w", grid)).max()
        slope_scale = np.abs(m.field_rows("w", grid, 1)).max()
        if name in ("strain", "voltage") or name.startswith(("strain_", "voltage_")):
            scale = b * m.params["E3"] * m.params["h3"] * max(w_scale, m.params["h3"] * slope_scale)
            if name.startswith("voltage_"):
                scale = scale * abs(m.patch_voltage_gain(int(name.split("_")[1])))
            elif name == "voltage" and m.piecewise:
                scale = scale * max(abs(m.patch_voltage_gain(k)) for k in range(1, m.layout.n_patches + 1))
            elif name == "voltage":
                per_strain, per_moment = m.voltage_gains()
                scale = scale * abs(per_strain) + abs(per_moment) * slope_scale
        elif name == "tip_moment":
            scale = slope_scale
        elif name == "line_load":
            scale = L * w_scale
        else:
            scale = w_scale
        return bool(np.abs(col).max() <= ZERO_SIGNAL * scale)

    def require_signal(self, input: str, output: str) -> None:
        """Refuse (ProblemError naming the cause) a loop from ``input`` to ``output``
        when either is identically zero: feedback on it would mean nothing."""
        p = self.model.problem
        if self.input_is_zero(input):
            if input == "strain" and not p.has_treatment:
                raise ProblemError("[core]: no treatment, the strain input has no authority"
                                   " (a bare beam has no constraining layer to strain)")  # fmt: skip
            where = {"tip_force": "x = L", "tip_moment": "x = L"}.get(input, "")
            raise ProblemError(
                f"input {input!r}: identically zero on this {p.beam.supports} beam"
                + (f" ({where} is a support; use point_force at [excitation] position)" if where else "")
            )
        if self.output_is_zero(output):
            raise ProblemError(
                f"output {output!r}: identically zero on this {p.beam.supports} beam (measured at a support);"
                " use sensor_displacement / sensor_velocity at [beam] sensor_position"
            )

    def output(self, name: str, x_position: float | None = None):
        """(C, D, E) of one output: y = C x + D u + E u'."""
        rq, rv = self.output_rows(name, x_position)
        return rq @ self.Px + rv @ self.Vx, rq @ self.Pu + rv @ self.Vu, rv @ self.Vdu

    def outputs(self, names=("tip_displacement", "tip_velocity", "tip_slope", "tip_slope_rate")):
        """Stacked (C, D, E) of several outputs."""
        parts = [self.output(n) for n in names]
        return tuple(np.vstack([p[i] for p in parts]) for i in range(3))

    def to_control(self, outputs=("tip_displacement", "tip_velocity", "tip_slope", "tip_slope_rate")):
        """python-control ``StateSpace`` with named signals. Outputs that would
        need the input's derivative (E != 0) are refused rather than dropped."""
        import control

        C, D, E = self.outputs(outputs)
        bad = [n for n, row in zip(outputs, E) if np.any(np.abs(row) > 1e-12 * max(1.0, np.abs(C).max()))]
        if bad:
            raise ValueError(
                f"outputs: {bad} respond to the input's rate through the massless axial coordinates;"
                " use StateSpaceModel.output() (C, D, E) or set [discretisation] axial_inertia = true"
            )
        return control.ss(self.A, self.B, C, D, inputs=list(self.inputs), outputs=list(outputs),
                          states=self.n_states, name=self.model.problem.name)  # fmt: skip

    def dynamics_function(self) -> ca.Function:
        """CasADi ``Function('f', [x, u], [x'])`` for optimal control."""
        x = ca.SX.sym("x", self.n_states)
        u = ca.SX.sym("u", len(self.inputs))
        return ca.Function("f", [x, u], [ca.mtimes(ca.DM(self.A), x) + ca.mtimes(ca.DM(self.B), u)], ["x", "u"], ["xdot"])

    # -- energies along a trajectory ----------------------------------------------
    def energies(self, x, u=None, du=None) -> dict[str, np.ndarray]:
        """T, U1, U2, U3, W1, W2, W_moment, R (thesis eqs 4-10) at states ``x``
        (shape (n_states,) or (n_times, n_states)) with inputs ``u``."""
        x = np.atleast_2d(x)
        nt = x.shape[0]
        u = np.zeros((nt, len(self.inputs))) if u is None else np.atleast_2d(u) * np.ones((nt, 1))
        du = np.zeros_like(u) if du is None else np.atleast_2d(du) * np.ones((nt, 1))
        q = x @ self.Px.T + u @ self.Pu.T
        qd = x @ self.Vx.T + u @ self.Vu.T + du @ self.Vdu.T
        full_u = u @ self._input_to_model().T
        rows = [self.model.energies(q[i], qd[i], full_u[i]) for i in range(nt)]
        out = {k: np.array([r[k] for r in rows]) for k in rows[0]}
        if "point_force" in self.inputs:  # its work P w(x_P) is not one of the model's raw inputs
            w_at = q @ self.model.field_rows("w", self.model.load_position)[0]
            out["W1"] = out["W1"] + u[:, self.inputs.index("point_force")] * w_at
        return out

    def _input_to_model(self) -> np.ndarray:
        """Map from this model's inputs to the model's raw inputs (strain, tip_force, line_load, tip_moment,
        then a patch model's strain_k); ``point_force`` maps to none (its work is added by :meth:`energies`)."""
        m = self.model
        raw = m.symbolic.raw_inputs
        T = np.zeros((len(raw), len(self.inputs)))
        for j, name in enumerate(self.inputs):
            if name == "voltage" and m.piecewise:
                for k in range(1, m.layout.n_patches + 1):
                    T[raw.index(f"strain_{k}"), j] = m.patch_voltage_gain(k)
            elif name == "voltage":
                s, mo = m.voltage_gains()
                T[0, j], T[3, j] = s, mo
            elif name.startswith("voltage_"):
                T[raw.index("strain_" + name.split("_")[1]), j] = m.patch_voltage_gain(int(name.split("_")[1]))
            elif name == "point_force":
                continue
            else:
                T[raw.index(name), j] = 1.0
        return T


def _cores(model: BeamModel) -> list[tuple[str, str]]:
    """(problem-file name, parameter suffix) of every core of the model."""
    if model.piecewise:
        return [(f"[[patch]] {k} core", f"_{k}") for k in range(1, model.layout.n_patches + 1)]
    return [("[core]", "")] if model.problem.has_treatment else []


def _split(mask_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    zero = ~np.any(mask_rows != 0.0, axis=1)
    return np.flatnonzero(~zero), np.flatnonzero(zero)


def state_space(
    model: BeamModel, inputs=("strain", "tip_force", "line_load"), *, reference_frequency: float | None = None
) -> StateSpaceModel:
    """Reduce the Ritz model with a Kelvin-Voigt core to first-order form.

    (An internal-variable GHM/ADF/Prony core instead: :func:`acld_opt.physics.viscoelastic.viscoelastic_state_space`,
    ``docs/materials.md``, section 8.)

    Parameters
    ----------
    model : BeamModel
    inputs : sequence of str
        Columns of B: any of ``strain``, ``tip_force``, ``line_load``, ``tip_moment``, ``voltage``,
        ``point_force`` (at the problem's load position).
    reference_frequency : float, optional
        omega_ref [rad/s] of the Kelvin-Voigt equivalent (default: the problem's
        ``[core] reference_frequency``). The core's damping
        C = G2 eta / omega_ref (...) equals the complex modulus at omega_ref only.
    """
    if reference_frequency is not None:
        if not reference_frequency > 0:
            raise ValueError(f"reference_frequency: must be > 0 rad/s, got {reference_frequency!r}")
        names = [f"omega_ref_{k}" for k in range(1, model.layout.n_patches + 1)] if model.piecewise else ["omega_ref"]
        model = model.with_parameters(**{n: reference_frequency for n in names})
    if model.has_layer_loss:
        raise ProblemError(
            "[base] loss_factor / [free_layer] loss_factor: a constant (hysteretic) loss factor has no causal"
            " time-domain form, so the state space (stability, design, simulate) needs them 0; the modes and the"
            " frequency response take them"
        )
    for tag, suffix in _cores(model):
        if model.params["eta" + suffix] > 0 and not np.isfinite(model.params["omega_ref" + suffix]):
            raise ProblemError(
                f"{tag} reference_frequency: required for a time-domain (Kelvin-Voigt) core, which equals the"
                " complex modulus only there; set it in the problem file (rad/s, e.g. near the first mode)"
            )
    M, C, K = model.matrices["M"], model.matrices["C"], model.stiffness
    Bq = model.input_matrix(inputs)
    n, nu = M.shape[0], Bq.shape[1]
    im, iz = _split(M)
    # Among the massless coordinates, those with damping (rows of C) are the slip.
    Czz = C[np.ix_(iz, iz)]
    loc_c, loc_d = _split(Czz)
    ic, id_ = iz[loc_c], iz[loc_d]
    if np.any(C[np.ix_(id_, np.r_[im, ic])] != 0.0):
        raise ArithmeticError("state_space: damping couples to condensed coordinates (C not structured as expected)")
    blk = lambda X, r, c: X[np.ix_(r, c)]
    na, nc = im.size, ic.size
    # Statics of d:  d = Dm a + Dc c + Du u.
    Kdd = blk(K, id_, id_)
    if id_.size:
        Dm = -np.linalg.solve(Kdd, blk(K, id_, im))
        Dc = -np.linalg.solve(Kdd, blk(K, id_, ic))
        Du = np.linalg.solve(Kdd, Bq[id_])
    else:
        Dm, Dc, Du = np.zeros((0, na)), np.zeros((0, nc)), np.zeros((0, nu))

    def condensed(rows):
        """K and B of ``rows`` after substituting d."""
        Kd = blk(K, rows, id_)
        return blk(K, rows, im) + Kd @ Dm, blk(K, rows, ic) + Kd @ Dc, Bq[rows] - Kd @ Du

    Kma, Kmc, Bm = condensed(im)
    Kca, Kcc, Bc = condensed(ic)
    # Slip:  c' = Ga a + Gv a' + Gc c + Gu u.
    if nc:
        Ccc = blk(C, ic, ic)
        Ga, Gv = -np.linalg.solve(Ccc, Kca), -np.linalg.solve(Ccc, blk(C, ic, im))
        Gc, Gu = -np.linalg.solve(Ccc, Kcc), np.linalg.solve(Ccc, Bc)
    else:
        Ga, Gv, Gc, Gu = (np.zeros((0, k)) for k in (na, na, 0, nu))
    Mmm, Cmm, Cmc = blk(M, im, im), blk(C, im, im), blk(C, im, ic)
    Minv = np.linalg.inv(Mmm)
    # a'' = -Minv [Kma a + Cmm a' + Kmc c + Cmc c'] + Minv Bm u
    Aa = -Minv @ (Kma + Cmc @ Ga)
    Av = -Minv @ (Cmm + Cmc @ Gv)
    Ac = -Minv @ (Kmc + Cmc @ Gc)
    Au = Minv @ (Bm - Cmc @ Gu)
    nx = 2 * na + nc
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nu))
    A[:na, na : 2 * na] = np.eye(na)
    A[na : 2 * na] = np.hstack([Aa, Av, Ac])
    B[na : 2 * na] = Au
    A[2 * na :] = np.hstack([Ga, Gv, Gc])
    B[2 * na :] = Gu
    # Recovery of q and q'.
    Px, Pu = np.zeros((n, nx)), np.zeros((n, nu))
    Px[im, :na] = np.eye(na)
    Px[ic, 2 * na :] = np.eye(nc)
    Px[id_] = np.hstack([Dm, np.zeros((id_.size, na)), Dc])
    Pu[id_] = Du
    Vx, Vu, Vdu = np.zeros((n, nx)), np.zeros((n, nu)), np.zeros((n, nu))
    Vx[im, na : 2 * na] = np.eye(na)
    Vx[ic], Vu[ic] = A[2 * na :], B[2 * na :]
    # d' = Dm a' + Dc c' + Du u'
    Vx[id_] = Dm @ np.hstack([np.zeros((na, na)), np.eye(na), np.zeros((na, nc))]) + Dc @ A[2 * na :]
    Vu[id_] = Dc @ B[2 * na :]
    Vdu[id_] = Du
    return StateSpaceModel(A, B, Px, Pu, Vx, Vu, Vdu, model, tuple(inputs), na)


def energy_coordinates(ss: StateSpaceModel) -> np.ndarray:
    """R with |R x|^2 = q^T K q + q'^T M q' = 2 (T + U) for inputs at rest."""
    if hasattr(ss, "energy_form"):  # an internal-variable core (acld_opt.physics.viscoelastic)
        return np.linalg.cholesky(ss.energy_form()).T
    K, M = ss.model.stiffness, ss.model.matrices["M"]
    Q = ss.Px.T @ K @ ss.Px + ss.Vx.T @ M @ ss.Vx
    return np.linalg.cholesky(0.5 * (Q + Q.T)).T
