"""Ritz-Galerkin model of a beam with ACLD patches, on a basis that is piecewise on the segments.

Why piecewise: across a patch end the bending stiffness jumps, so w's curvature jumps; one set of
global polynomials over [0, L] then converges only algebraically. Here the beam is cut at every patch
end into segments, and each field is a polynomial on each segment (a hierarchical p-version basis):

* w (C1): Hermite cubics carrying the nodal displacement W and slope T = w_x at every segment end
  (shared by the two segments that meet there) plus interior bubbles that vanish with their slope at
  both ends (:func:`acld_opt.physics.basis.ritz_basis` with v0, d0, v1, d1);
* u3, the base's axial displacement (C0): nodal values with linear hats plus bubbles (v0, v1);
* s_k = u1 - u3 + h_k w_x, the slip of patch k: on its own segment only, the nested Ritz functions of
  the full-length model with the patch's layer-end conditions (s(start) = 0 for a root clamped at the
  wall, s(L) = 0 for a tip tied to the tip body or wall).

Essential conditions of the supports remove nodal unknowns. A segment as long as the beam gets the
polynomial degree the full-length model has at the same ``n`` (w: n + c_w - 1 with c_w its support
conditions; u3: n + c_u - 1), so one patch over [0, L] spans exactly the full-length model's space
and the two agree to round-off; shorter segments get a fixed number of functions fewer
(:func:`segment_deficit`). The energies are written once in CasADi as in :mod:`acld_opt.physics.model`; the
segment ends (patch starts and ends) and every thickness are symbolic parameters, so matrix
sensitivities to the geometry come by AD (a slope unknown enters each segment scaled by its
symbolic length).

Parameters: the beam's (``E3, h3, rho3, L, b, Mt, Jt, eta3``) and, per patch k = 1..N,
``E1_k, h1_k, rho1_k, G2_k, eta_k, h2_k, rho2_k, omega_ref_k, start_k, end_k``. Raw inputs:
``strain`` (every patch driven together), ``tip_force``, ``line_load``, ``tip_moment``, then
``strain_k`` (patch k alone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.polynomial import polynomial as poly

from ..problem.schema import Problem
from .basis import gauss_points, ritz_basis

BEAM_PARAMETERS = ("E3", "h3", "rho3", "L", "b", "Mt", "Jt", "eta3")
PATCH_PARAMETERS = ("E1", "h1", "rho1", "G2", "eta", "h2", "rho2", "omega_ref", "start", "end")
BASE_INPUTS = ("strain", "tip_force", "line_load", "tip_moment")

# Hermite cubics on [0, 1] (power coefficients): value at 0, slope at 0, value at 1, slope at 1.
_HERMITE = (np.array([1.0, 0, -3, 2]), np.array([0, 1.0, -2, 1]), np.array([0, 0, 3.0, -2]), np.array([0, 0, -1.0, 1]))
_HATS = (np.array([1.0, -1.0]), np.array([0.0, 1.0]))


def patch_parameter(name: str, k: int) -> str:
    """The model parameter of patch ``k`` (from 1), e.g. ``patch_parameter("start", 2) == "start_2"``."""
    return f"{name}_{k}"


def parameter_names(n_patches: int) -> tuple[str, ...]:
    return BEAM_PARAMETERS + tuple(patch_parameter(p, k + 1) for k in range(n_patches) for p in PATCH_PARAMETERS)


def raw_inputs(n_patches: int) -> tuple[str, ...]:
    return BASE_INPUTS + tuple(f"strain_{k + 1}" for k in range(n_patches))


def parameter_values(problem: Problem) -> dict[str, float]:
    """The piecewise model's parameters [SI] read from a problem with ``[[patch]]`` entries."""
    p, beam = problem, problem.beam
    values = {"E3": p.base.youngs_modulus, "h3": p.base.thickness, "rho3": p.base.density, "L": beam.length,
              "b": beam.width, "Mt": beam.tip_mass, "Jt": beam.tip_rotary_inertia, "eta3": p.base.loss_factor}  # fmt: skip
    for k, pa in enumerate(p.patches, start=1):
        cl, core = pa.constraining_layer, pa.core
        omega_ref = core.reference_frequency if core.reference_frequency is not None else math.inf
        for name, v in zip(PATCH_PARAMETERS, (cl.youngs_modulus, cl.thickness, cl.density, core.shear_modulus,
                                              core.loss_factor, core.thickness, core.density, omega_ref,
                                              pa.start, pa.end)):  # fmt: skip
            values[patch_parameter(name, k)] = v
    return values


@dataclass(frozen=True)
class PiecewiseLayout:
    """The structure of a patch model: segments, end conditions and the basis size.

    ``segments``: per segment, the patch index (0-based) it carries or -1 for the bare base;
    ``w_fixed`` / ``u_fixed``: nodal unknowns removed by the supports, as (node, "W"|"T"|"U");
    ``slip``: per patch, the end conditions of its slip field; ``n``: as in the full-length model, for
    a segment as long as the beam; ``deficits``: how many functions fewer each segment has
    (:func:`segment_deficit`); ``c_w``, ``c_u``: the support conditions of w and u3 (the full-length
    model's degree n + c - 1).
    """

    segments: tuple[int, ...]
    w_fixed: tuple[tuple[int, str], ...]
    u_fixed: tuple[tuple[int, str], ...]
    slip: tuple[tuple[str, ...], ...]
    n: int
    deficits: tuple[int, ...]
    c_w: int
    c_u: int

    def order(self, j: int, n: int | None = None) -> int:
        """Functions per field on segment j in a model of size ``n`` (default the build's)."""
        n = self.n if n is None else n
        return max(min(n, 2), n - self.deficits[j])

    def w_bubbles(self, j: int, n: int | None = None) -> int:
        return max(self.order(j, n) + self.c_w - 4, 0)

    def u_bubbles(self, j: int, n: int | None = None) -> int:
        return max(self.order(j, n) + self.c_u - 2, 0)

    def slip_functions(self, k: int, n: int | None = None) -> int:
        return self.order(self.segments.index(k), n)

    @property
    def n_patches(self) -> int:
        return len(self.slip)

    @property
    def fields(self) -> tuple[str, ...]:
        return ("w", "u3") + tuple(f"s{k + 1}" for k in range(self.n_patches))

    @property
    def coordinates(self) -> tuple[tuple[str, int, int], ...]:
        """Every unknown as (field, segment or node, index): index -1 is a nodal W/U, -2 a nodal T,
        k >= 0 the k-th bubble (or Ritz function of a slip)."""
        out = []
        nodes = len(self.segments) + 1
        for j in range(nodes):
            if (j, "W") not in self.w_fixed:
                out.append(("w", j, -1))
            if (j, "T") not in self.w_fixed:
                out.append(("w", j, -2))
        out += [("w_b", j, k) for j in range(len(self.segments)) for k in range(self.w_bubbles(j))]
        out += [("u3", j, -1) for j in range(nodes) if (j, "U") not in self.u_fixed]
        out += [("u3_b", j, k) for j in range(len(self.segments)) for k in range(self.u_bubbles(j))]
        out += [(f"s{k + 1}", k, i) for k in range(self.n_patches) for i in range(self.slip_functions(k))]
        return tuple(out)

    def kept(self, n: int) -> np.ndarray:
        """Positions of the unknowns kept by a model with ``n`` instead of ``self.n`` (nested bubbles)."""
        def limit(f, j):
            if f == "w_b":
                return self.w_bubbles(j, n)
            if f == "u3_b":
                return self.u_bubbles(j, n)
            return self.slip_functions(j, n)  # a slip: j is its patch

        keep = [i for i, (f, j, k) in enumerate(self.coordinates) if k < 0 or k < limit(f, j)]
        return np.array(keep, dtype=int)

    def field_of(self, coordinate: tuple[str, int, int]) -> str:
        return coordinate[0].split("_b")[0]


def piecewise_layout(problem: Problem, n: int) -> PiecewiseLayout:
    """The segments of ``problem``'s patches and the unknowns of a basis of size ``n``."""
    L = problem.beam.length
    order = sorted(range(len(problem.patches)), key=lambda k: problem.patches[k].start)
    segments, x = [], 0.0
    for k in order:
        pa = problem.patches[k]
        if pa.start > x:
            segments.append(-1)
        segments.append(k)
        x = pa.end
    if x < L * (1 - 1e-12):
        segments.append(-1)
    last = len(segments)
    supports = problem.beam.supports
    w_fixed = {"clamped-free": ((0, "W"), (0, "T")), "pinned-pinned": ((0, "W"), (last, "W")),
               "clamped-clamped": ((0, "W"), (0, "T"), (last, "W"), (last, "T"))}[supports]  # fmt: skip
    u_fixed = ((0, "U"), (last, "U")) if supports == "clamped-clamped" else ((0, "U"),)
    slip = []
    for pa in problem.patches:
        cl = pa.constraining_layer
        slip.append((("v0",) if cl.root == "clamped" else ()) + (("v1",) if cl.tip == "tied" else ()))
    ends = np.r_[0.0, [problem.patches[k].end if k >= 0 else np.nan for k in segments]]
    for j, k in enumerate(segments):  # a bare segment ends where the next patch starts (or at L)
        if k < 0:
            ends[j + 1] = problem.patches[segments[j + 1]].start if j + 1 < len(segments) else L
    deficits = tuple(segment_deficit(float(f)) for f in np.diff(ends) / L)
    return PiecewiseLayout(tuple(segments), w_fixed, u_fixed, tuple(slip), n, deficits,
                           len(w_fixed), len(u_fixed))  # fmt: skip


#: Functions per field a segment of vanishing length has fewer than one as long as the beam.
SEGMENT_DEFICIT = 8


def segment_deficit(fraction: float) -> int:
    """How many functions per field fewer than n a segment of ``fraction`` L gets: 0 on a segment as long
    as the beam (the full-length model's basis), floor(8 (1 - sqrt(fraction))) on shorter ones (4 at a
    quarter of L, 6 at a twentieth). A fixed offset, not a fraction of n, so that every segment gains
    the same functions when n grows: the convergence check (``converged_n_modes``, n against n + 2)
    then sees every segment's error, where a per-segment floor would hide a short segment's. Why fewer:
    a short segment resolves the same wavelengths with a lower degree. Measured: the five patch
    layouts of tests/test_galerkin_vs_exact.py stay within 1.3e-8 of the exact solution at their
    converged n; at n = 10 the two-patch beam has 66 unknowns instead of 100, three patches 87 instead
    of 150."""
    return math.floor(SEGMENT_DEFICIT * (1.0 - math.sqrt(min(max(fraction, 0.0), 1.0))) + 1e-9)


def _power_rows(coeffs, xi, derivative: int) -> np.ndarray:
    return np.column_stack([poly.polyval(xi, poly.polyder(c, derivative) if derivative else c) for c in coeffs])


class LocalBasis:
    """Shape functions on the reference segment [0, 1] (xi) for one layout."""

    def __init__(self, layout: PiecewiseLayout):
        # nested bases: a segment with fewer bubbles takes the first columns of the largest
        nw = max(layout.w_bubbles(j) for j in range(len(layout.segments)))
        nu = max(layout.u_bubbles(j) for j in range(len(layout.segments)))
        self.w_bubbles = ritz_basis(nw, ("v0", "d0", "v1", "d1")) if nw else None
        self.u_bubbles = ritz_basis(nu, ("v0", "v1")) if nu else None
        self.slips = [ritz_basis(layout.slip_functions(k), c) for k, c in enumerate(layout.slip)]

    def w(self, xi, derivative: int = 0, bubbles: int | None = None) -> np.ndarray:
        """Columns: W0, T0 (per unit segment length), W1, T1 (idem), then the first ``bubbles``
        (default all) bubbles [d^k/dxi^k]."""
        rows = _power_rows(_HERMITE, np.atleast_1d(xi), derivative)
        if self.w_bubbles is not None:
            rows = np.hstack([rows, self.w_bubbles.evaluate(xi, derivative)])
        return rows if bubbles is None else rows[:, : 4 + bubbles]

    def u(self, xi, derivative: int = 0, bubbles: int | None = None) -> np.ndarray:
        rows = _power_rows(_HATS, np.atleast_1d(xi), derivative)
        if self.u_bubbles is not None:
            rows = np.hstack([rows, self.u_bubbles.evaluate(xi, derivative)])
        return rows if bubbles is None else rows[:, : 2 + bubbles]

    @property
    def degree(self) -> int:
        degrees = [3 + (self.w_bubbles.size if self.w_bubbles is not None else 0)]
        degrees += [b.degree for b in self.slips]
        return max(degrees)


class PiecewiseSymbolic:
    """The CasADi graph of one piecewise layout: energies and their derivatives (as ``_Symbolic``)."""

    def __init__(self, layout: PiecewiseLayout, energy_names: tuple[str, ...]):
        self.layout = layout
        self.local = LocalBasis(layout)
        self.parameter_names = parameter_names(layout.n_patches)
        self.raw_inputs = raw_inputs(layout.n_patches)
        coords = layout.coordinates
        self.index = {c: i for i, c in enumerate(coords)}
        nq = len(coords)
        self.q = ca.MX.sym("q", nq)
        self.qd = ca.MX.sym("qd", nq)
        self.u = ca.MX.sym("u", len(self.raw_inputs))
        self.p = ca.MX.sym("p", len(self.parameter_names))
        P = dict(zip(self.parameter_names, ca.vertsplit(self.p)))
        xg, wg = gauss_points(self.local.degree + 2)
        E = self._energies(P, xg, wg)
        self.energy_function = ca.Function("energies", [self.q, self.qd, self.u, self.p],
                                           [E[k] for k in energy_names], ["q", "qd", "u", "p"], list(energy_names))  # fmt: skip
        W = E["W1"] + E["W2"] + E["W_moment"]
        mats = {
            "M": ca.hessian(E["T"], self.qd)[0],
            "K_ext": ca.hessian(E["U1"], self.q)[0],
            "K_bend": ca.hessian(E["U2"], self.q)[0],
            "K_shear": ca.hessian(E["U3"], self.q)[0],
            "C": ca.hessian(E["R"], self.qd)[0],
            "B_all": ca.jacobian(ca.gradient(W, self.q), self.u),
            "K_base": ca.hessian(E["U_base"], self.q)[0],
        }
        for k in range(layout.n_patches):  # each patch's core takes its own loss factor
            mats[f"K_shear_{k + 1}"] = ca.hessian(E[f"U3_{k + 1}"], self.q)[0]
        self.matrix_names = tuple(mats)
        self.matrix_function = ca.Function("matrices", [self.p], list(mats.values()), ["p"], list(mats))
        self._mats = mats

    def pvec(self, params: dict[str, float]) -> list[float]:
        return [params[k] for k in self.parameter_names]

    @property
    def matrix_jacobian(self) -> ca.Function:
        if not hasattr(self, "_jac"):
            self._jac = ca.Function("matrix_jacobians", [self.p],
                                    [ca.jacobian(ca.vec(m), self.p) for m in self._mats.values()])  # fmt: skip
        return self._jac

    # -- the segments ------------------------------------------------------------
    def _nodes(self, P):
        """Segment ends x_0 = 0 < ... < x_S = L as expressions of the parameters. A patch end on a
        beam end is that beam end (0 or L), so it does not move with start_k / end_k."""
        seg, xs = self.layout.segments, [ca.MX(0.0)]
        for j, k in enumerate(seg):
            if j == len(seg) - 1:
                xs.append(P["L"])
            elif k >= 0:
                xs.append(P[patch_parameter("end", k + 1)])
            else:
                xs.append(P[patch_parameter("start", seg[j + 1] + 1)])
        return xs

    def _coord(self, vec, key):
        i = self.index.get(key)
        return vec[i] if i is not None else ca.MX(0.0)

    def local_w(self, vec, j: int, length):
        """Local coefficients of w on segment j: [W_j, l T_j, W_j+1, l T_j+1, bubbles]."""
        parts = [self._coord(vec, ("w", j, -1)), length * self._coord(vec, ("w", j, -2)),
                 self._coord(vec, ("w", j + 1, -1)), length * self._coord(vec, ("w", j + 1, -2))]  # fmt: skip
        parts += [self._coord(vec, ("w_b", j, k)) for k in range(self.layout.w_bubbles(j))]
        return ca.vertcat(*parts)

    def local_u(self, vec, j: int):
        parts = [self._coord(vec, ("u3", j, -1)), self._coord(vec, ("u3", j + 1, -1))]
        parts += [self._coord(vec, ("u3_b", j, k)) for k in range(self.layout.u_bubbles(j))]
        return ca.vertcat(*parts)

    def local_s(self, vec, k: int):
        return ca.vertcat(*[self._coord(vec, (f"s{k + 1}", k, i)) for i in range(self.layout.slip_functions(k))])

    def _energies(self, P, xg, wg):
        b = P["b"]
        xs = self._nodes(P)
        nodes = len(self.layout.segments)
        E = {k: ca.MX(0) for k in ("T", "U1", "U2", "U3", "W1", "W2", "W_moment", "R", "U_base", "U_free")}
        eps, F, p_line, M_tip = ca.vertsplit(self.u[:4])
        eps_k = ca.vertsplit(self.u[4:]) if self.layout.n_patches else []
        Nw = [ca.DM(self.local.w(xg, d)) for d in range(3)]
        Nu = [ca.DM(self.local.u(xg, d)) for d in range(2)]
        for j, k in enumerate(self.layout.segments):
            l = xs[j + 1] - xs[j]
            wq = ca.DM(wg) * l

            def integral(f, wq=wq):
                return ca.dot(wq, f)

            cw, cwd = self.local_w(self.q, j, l), self.local_w(self.qd, j, l)
            cu = self.local_u(self.q, j)
            nw, nu = cw.shape[0], cu.shape[0]  # this segment's functions: the first columns (nested)
            w, w_t = ca.mtimes(Nw[0][:, :nw], cw), ca.mtimes(Nw[0][:, :nw], cwd)
            w_xx = ca.mtimes(Nw[2][:, :nw], cw) / l**2
            u3_x = ca.mtimes(Nu[1][:, :nu], cu) / l
            U_bend3 = 0.5 * b * P["E3"] * P["h3"] ** 3 / 12 * integral(w_xx**2)
            U_ext3 = 0.5 * b * P["E3"] * P["h3"] * integral(u3_x**2)
            E["T"] += 0.5 * b * P["rho3"] * P["h3"] * integral(w_t**2)
            E["U2"] += U_bend3
            E["U1"] += U_ext3
            E["U_base"] += U_bend3 + U_ext3
            E["W1"] += p_line * integral(w)
            if k < 0:
                continue

            def g(name, k=k):
                return P[patch_parameter(name, k + 1)]

            Ns = [ca.DM(self.local.slips[k].evaluate(xg, d)) for d in range(2)]
            cs, csd = self.local_s(self.q, k), self.local_s(self.qd, k)
            s, s_x, s_t = ca.mtimes(Ns[0], cs), ca.mtimes(Ns[1], cs) / l, ca.mtimes(Ns[0], csd)
            h = g("h2") + g("h1") / 2 + P["h3"] / 2
            u1_x = s_x + u3_x - h * w_xx
            E["T"] += 0.5 * b * (g("rho2") * g("h2") + g("rho1") * g("h1")) * integral(w_t**2)
            E["U2"] += 0.5 * b * g("E1") * g("h1") ** 3 / 12 * integral(w_xx**2)
            E["U1"] += 0.5 * b * g("E1") * g("h1") * integral(u1_x**2)
            U3k = 0.5 * b * g("G2") / g("h2") * integral(s**2)
            E[f"U3_{k + 1}"] = U3k
            E["U3"] += U3k
            E["W2"] += b * g("E1") * g("h1") * (eps + eps_k[k]) * integral(u1_x)
            E["R"] += 0.5 * b * g("G2") * g("eta") / g("omega_ref") / g("h2") * integral(s_t**2)
        tip_w = self.local_w(self.q, nodes - 1, xs[-1] - xs[-2])
        tip_wd = self.local_w(self.qd, nodes - 1, xs[-1] - xs[-2])
        l_last = xs[-1] - xs[-2]
        N1 = [ca.DM(self.local.w(1.0, d, self.layout.w_bubbles(nodes - 1))) for d in range(2)]
        w_tip, wt_tip = ca.mtimes(N1[0], tip_w), ca.mtimes(N1[0], tip_wd)
        slope_tip, slope_rate_tip = ca.mtimes(N1[1], tip_w) / l_last, ca.mtimes(N1[1], tip_wd) / l_last
        E["T"] += 0.5 * P["Mt"] * wt_tip**2 + 0.5 * P["Jt"] * slope_rate_tip**2
        E["W1"] += F * w_tip
        E["W_moment"] = M_tip * slope_tip
        return E

    # -- numeric rows --------------------------------------------------------------
    def node_positions(self, params: dict[str, float]) -> np.ndarray:
        """x [m] of the segment ends at parameter values ``params``."""
        if not hasattr(self, "_node_function"):
            P = dict(zip(self.parameter_names, ca.vertsplit(self.p)))
            self._node_function = ca.Function("nodes", [self.p], [ca.vertcat(*self._nodes(P))])
        return np.array(self._node_function(self.pvec(params))).ravel()


def check_segments(sym: PiecewiseSymbolic, params: dict[str, float]) -> None:
    """Refuse parameter values that reorder or collapse the layout's segments."""
    x = sym.node_positions(params)
    if np.any(np.diff(x) <= 1e-9 * x[-1]):
        raise ValueError(f"patch geometry: the segment ends {np.round(x, 12).tolist()} m must increase strictly"
                         " (a patch moved onto or past its neighbour or a beam end: a different layout)")  # fmt: skip


def field_rows(sym: PiecewiseSymbolic, params, name: str, x, derivative: int = 0) -> np.ndarray:
    """Rows r (over the layout's full q) with field^(derivative)(x) = r @ q; name w, u3, s1..sN or u1_k."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    lay, nodes = sym.layout, sym.node_positions(params)
    L = nodes[-1]
    if np.any(x < -1e-12 * L) or np.any(x > L * (1 + 1e-12)):
        raise ValueError(f"x: positions must lie in [0, L] = [0, {L:g}] m")
    if name.startswith("u1_"):  # the constraining layer of patch k: u1 = s_k + u3 - h_k w_x
        k = int(name.split("_")[1])
        h = params[patch_parameter("h2", k)] + params[patch_parameter("h1", k)] / 2 + params["h3"] / 2
        return (field_rows(sym, params, f"s{k}", x, derivative) + field_rows(sym, params, "u3", x, derivative)
                - h * field_rows(sym, params, "w", x, derivative + 1))  # fmt: skip
    if name not in lay.fields:
        raise ValueError(f"field: {name!r} is not a field of this model ({', '.join(lay.fields)})")
    rows = np.zeros((x.size, len(lay.coordinates)))
    seg = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, len(lay.segments) - 1)
    if name[0] == "s":  # a slip lives on its patch's segment, both ends included
        j = lay.segments.index(int(name[1:]) - 1)
        inside = (x >= nodes[j] - 1e-12 * L) & (x <= nodes[j + 1] + 1e-12 * L)
        seg = np.where(inside, j, -1)
    for r, (xr, j) in enumerate(zip(x, seg)):
        if j < 0:
            continue
        l = nodes[j + 1] - nodes[j]
        xi = (xr - nodes[j]) / l
        if name == "w":
            vals = sym.local.w(xi, derivative)[0] / l**derivative
            keys = [("w", j, -1), ("w", j, -2), ("w", j + 1, -1), ("w", j + 1, -2)]
            keys += [("w_b", j, k) for k in range(lay.w_bubbles(j))]
            vals = vals.copy()
            vals[[1, 3]] *= l  # the slope unknowns enter scaled by the segment length
        elif name == "u3":
            vals = sym.local.u(xi, derivative)[0] / l**derivative
            keys = [("u3", j, -1), ("u3", j + 1, -1)] + [("u3_b", j, k) for k in range(lay.u_bubbles(j))]
        else:
            k = int(name[1:]) - 1
            vals = sym.local.slips[k].evaluate(min(max(xi, 0.0), 1.0), derivative)[0] / l**derivative
            keys = [(name, k, i) for i in range(lay.slip_functions(k))]
        for key, v in zip(keys, vals):
            i = sym.index.get(key)
            if i is not None:
                rows[r, i] += v
    return rows
