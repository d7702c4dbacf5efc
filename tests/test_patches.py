"""ACLD patches ([[patch]]): the problem rules and the piecewise Galerkin model (acld_opt.physics.piecewise).

References: the full-length model (one patch over [0, L] spans exactly its space, so its matrices
are the same up to a change of basis), the bare beam (a vanishing patch), successive
discretisations (spectral convergence), central finite differences (AD sensitivities). The exact
transfer-matrix reference is compared in tests/test_patches_exact.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from acld_opt import load_problem
from acld_opt.physics.eigen import complex_modes
from acld_opt.physics.model import build_model
from acld_opt.physics.statespace import state_space
from acld_opt.problem.reader import bundled_problem_path, problem_from_dict, read_toml_file
from acld_opt.problem.schema import Patch, ProblemError, Sensor

THESIS = load_problem("thesis_table1")
L = THESIS.beam.length


def _with_patches(problem, *spans, root=None, tip=None):
    cl = dataclasses.replace(problem.constraining_layer, root=root, tip=tip)
    core, base = problem.core, dataclasses.replace(problem, core=None, constraining_layer=None)
    return dataclasses.replace(base, patches=tuple(Patch(a, b, core, cl) for a, b in spans))


def _supports(supports):
    p = THESIS.replace(**{"beam.supports": supports}) if supports == "clamped-clamped" else THESIS
    if supports == "pinned-pinned":
        p = dataclasses.replace(THESIS, beam=dataclasses.replace(THESIS.beam, supports=supports),
                                constraining_layer=dataclasses.replace(THESIS.constraining_layer, root="free"))
    return p


def _modes(model, count=5):
    lam, _ = complex_modes(model.matrices["M"], model.complex_stiffness(), count)
    return np.sqrt(lam.real), lam.imag / lam.real


# -- one patch over [0, L] is today's model --------------------------------------------------
@pytest.mark.parametrize("supports", ["clamped-free", "pinned-pinned", "clamped-clamped"])
def test_full_length_patch_spans_the_full_length_model(supports):
    """The same polynomial space in another basis: R_old T = R_new on every field, and every matrix
    of the patch model equals T^T (matrix) T of the full-length one, to round-off (1e-12 of its norm)."""
    full = _supports(supports)
    cl = full.constraining_layer
    patch = dataclasses.replace(full, core=None, constraining_layer=None, patches=(Patch(0.0, L, full.core, cl),))
    n = 10
    a, b = build_model(full, n), build_model(patch, n)
    assert a.n_coordinates == b.n_coordinates
    x = np.linspace(0.0, L, 61)
    T = np.zeros((a.n_coordinates, b.n_coordinates))
    for old, new in (("w", "w"), ("u3", "u3"), ("s", "s1")):
        rows_a = np.vstack([a.field_rows(old, x, d) for d in (0, 1)])[:, a.field_mask(old)]
        rows_b = np.vstack([b.field_rows(new, x, d) for d in (0, 1)])[:, b.field_mask(new)]
        t, *_ = np.linalg.lstsq(rows_a, rows_b, rcond=None)
        assert np.abs(rows_a @ t - rows_b).max() < 1e-11 * np.abs(rows_b).max()
        T[np.ix_(a.field_mask(old), b.field_mask(new))] = t
    for name in ("M", "K_ext", "K_bend", "K_shear", "C", "K_base"):
        expected = T.T @ a.matrices[name] @ T
        assert np.abs(b.matrices[name] - expected).max() <= 1e-12 * np.abs(expected).max(), name
    np.testing.assert_allclose(b.matrices["B"], T.T @ a.matrices["B"], rtol=0, atol=1e-12 * np.abs(b.matrices["B"]).max())
    np.testing.assert_allclose(b.matrices["B_patch"][:, 0], b.matrices["B"][:, 0], rtol=1e-14, atol=0)
    # and the modes, through the (less well conditioned) eigen solve
    for va, vb in zip(_modes(a), _modes(b)):
        np.testing.assert_allclose(vb, va, rtol=1e-9)


def test_vanishing_patch_tends_to_the_bare_beam():
    """A mid-span patch of length l changes the frequencies in proportion to l (first order)."""
    bare = dataclasses.replace(THESIS, core=None, constraining_layer=None)
    f0, _ = _modes(build_model(bare, 14))
    shifts = []
    for frac in (1e-1, 1e-2, 1e-3):
        f, _ = _modes(build_model(_with_patches(THESIS, (0.05, 0.05 + frac * L)), 10))
        shifts.append(np.abs(f / f0 - 1).max())
    ratios = np.array(shifts[:-1]) / np.array(shifts[1:])
    assert shifts[-1] < 1e-3
    assert np.all((ratios > 7) & (ratios < 13)), ratios  # ~10x per decade of length


def test_piecewise_basis_converges_spectrally_across_patch_ends():
    """Two interior patches (curvature jumps at four points): successive n differ by less than
    1e-9 by n = 16, and the difference falls by orders of magnitude from n = 8 to 14 (achieved
    5.6e-3, 1.9e-5, 1.8e-8, 2.7e-11)."""
    p = _with_patches(THESIS, (0.01, 0.05), (0.06, 0.09), root="free")
    f = [np.concatenate(_modes(build_model(p, n))) for n in (8, 10, 12, 14, 16)]
    diffs = [np.abs(f[i + 1] / f[i] - 1).max() for i in range(4)]
    assert diffs[0] > 1e-4 and diffs[2] < 1e-6 and diffs[3] < 1e-9, diffs


def test_nested_truncation_equals_a_fresh_build():
    p = load_problem("cantilever_two_patches")
    full = build_model(p, 14)
    sub, fresh = full.truncated(8), build_model(p, 8)
    for name in ("M", "K_ext", "K_shear", "B", "B_patch"):
        # the Jacobi scaling of the coordinates differs (each build scales its own), the matrices agree after it
        s_sub, s_fresh = sub.coordinate_scale[sub.coordinate_indices], fresh.coordinate_scale[fresh.coordinate_indices]
        ms = sub.matrices[name] / (s_sub[:, None] * (s_sub[None, :] if name not in ("B", "B_patch") else 1))
        mf = fresh.matrices[name] / (s_fresh[:, None] * (s_fresh[None, :] if name not in ("B", "B_patch") else 1))
        np.testing.assert_allclose(ms, mf, rtol=0, atol=1e-12 * np.abs(mf).max())


# -- AD sensitivities to the geometry -------------------------------------------------------------
@pytest.mark.parametrize("parameter", ["start_2", "end_2", "end_1", "h2_1", "h1_2"])
def test_geometry_sensitivities_by_ad_match_finite_differences(parameter):
    m = build_model(load_problem("cantilever_two_patches"), 8)
    ad = m.matrix_sensitivities(parameter)
    v = m.params[parameter]
    step = 1e-6 * v
    hi, lo = m.with_parameters(**{parameter: v + step}), m.with_parameters(**{parameter: v - step})
    for name in ("M", "K_ext", "K_bend", "K_shear", "B_patch"):
        fd = (hi.matrices[name] - lo.matrices[name]) / (2 * step)
        # the central difference's round-off floor: 1e-16 |X| / step = 1e-10 |X| / v (B_patch does not
        # depend on the patch ends at all: integral of u1_x over a patch is a difference of end values)
        floor = 1e-8 * np.abs(m.matrices[name]).max() / v
        scale = max(np.abs(fd).max(), np.abs(ad[name]).max())
        assert np.abs(ad[name] - fd).max() <= 1e-5 * scale + floor, (parameter, name)


def test_geometry_that_reorders_segments_is_refused():
    m = build_model(load_problem("cantilever_two_patches"), 6)
    with pytest.raises(ValueError, match="segment ends"):
        m.with_parameters(start_2=0.02)  # before patch 1's end (30 mm)


# -- inputs and outputs ------------------------------------------------------------------------------
def test_common_strain_is_the_sum_of_the_patch_strains_and_sensors_read_the_field():
    p = load_problem("cantilever_two_patches")
    m = build_model(p)
    B = m.input_matrix(("strain", "strain_1", "strain_2"))
    np.testing.assert_allclose(B[:, 0], B[:, 1] + B[:, 2], rtol=0, atol=1e-14 * np.abs(B).max())
    volt = m.input_matrix(("voltage_2",))[:, 0]
    np.testing.assert_allclose(volt, B[:, 2] * (-1.9e-10 / 0.625e-3), rtol=1e-14)
    ss = state_space(m, ("strain_1", "strain_2", "point_force"))
    x = np.random.default_rng(1).normal(size=ss.n_states)
    q, qd = ss.Px @ x, ss.Vx @ x
    C_w, _, _ = ss.output("tip_w")
    C_m, _, _ = ss.output("w_85")
    assert C_w @ x == pytest.approx(float(m.field_rows("w", L)[0] @ q), rel=1e-12)
    assert C_m @ x == pytest.approx(float(m.field_rows("w", 0.085)[0] @ q), rel=1e-12)
    rates = p.replace(sensors=(Sensor("velocity", 0.07, "v"), Sensor("slope_rate", 0.07, "sr")))
    m2 = build_model(rates, m.n_modes)  # a sensor inside patch 2 cuts the basis there: another model
    ss2 = state_space(m2, ("strain_1",))
    x = np.random.default_rng(1).normal(size=ss2.n_states)
    qd = ss2.Vx @ x
    assert ss2.output("v")[0] @ x == pytest.approx(float(m2.field_rows("w", 0.07)[0] @ qd), rel=1e-12)
    assert ss2.output("sr")[0] @ x == pytest.approx(float(m2.field_rows("w", 0.07, 1)[0] @ qd), rel=1e-12)


def test_patch_strain_does_work_only_through_its_own_layer():
    """W2 (the piezo work) of patch 2's strain is b E1 h1 eps_2 integral of u1_x over patch 2 only."""
    m = build_model(load_problem("cantilever_two_patches"), 8)
    q = np.random.default_rng(2).normal(size=m.n_coordinates)
    eps = 3e-4
    w2 = m.energies(q, np.zeros_like(q), np.array([0, 0, 0, 0, 0, eps]))["W2"]
    t, wt = np.polynomial.legendre.leggauss(30)  # exact for the patch's polynomials
    x, wx = 0.07 + 0.015 * t, 0.015 * wt
    integral = wx @ (m.field_rows("u1_2", x, 1) @ q)
    cl = m.problem.patches[1].constraining_layer
    assert w2 == pytest.approx(m.params["b"] * cl.youngs_modulus * cl.thickness * eps * integral, rel=1e-12)
    off = m.field_rows("s2", np.array([0.01, 0.04, 0.095]), 1)
    assert not off.any()  # patch 2's slip (and layer) does not exist off its patch


# -- the problem rules -------------------------------------------------------------------------------
def _file(**edits):
    data = read_toml_file(bundled_problem_path("cantilever_two_patches"), "problem")
    for path, value in edits.items():
        target = data
        keys = path.split(".")
        for k in keys[:-1]:
            target = target[int(k)] if k.isdigit() else target[k]
        if value is None:
            del target[keys[-1]]
        else:
            target[keys[-1]] = value
    return data


@pytest.mark.parametrize("edits, message", [
    ({"patch.1.start": "20 mm"}, r"\[\[patch\]\] 2 start: overlaps patch 1"),
    ({"patch.1.end": "120 mm"}, r"\[\[patch\]\] 2 end: a patch must satisfy 0 <= start < end <= L"),
    ({"patch.1.end": "55 mm"}, r"\[\[patch\]\] 2 end: a patch must satisfy"),
    ({"patch.1.end": "55.001 mm"}, r"\[\[patch\]\] 2 end: the patch is .* shorter than L/1000"),
    ({"patch.1.constraining_layer.root": "clamped"}, r"\[\[patch\]\] 2 constraining_layer root: 'clamped' only at a wall"),
    ({"patch.0.constraining_layer.tip": "tied"}, r"\[\[patch\]\] 1 constraining_layer tip: 'tied' only at end = L"),
    ({"patch.0.core.thickness": "-1 mm"}, r"\[\[patch\]\] 1 core thickness: must be > 0"),
    ({"patch.0.core.colour": "red"}, r"\[\[patch\]\] 1 core colour: unknown key"),
    ({"patch.1.core": None}, r"\[\[patch\]\] 2 core: missing"),
    ({"patch.1.start": None}, r"\[\[patch\]\] 2 start: missing"),
    ({"sensor.0.position": "0.2 m"}, r"\[\[sensor\]\] 1 position: must lie on the beam"),
    ({"sensor.1.quantity": "strain"}, r"\[\[sensor\]\] 2 quantity: must be one of"),
    ({"sensor.1.name": "tip_w"}, r"\[\[sensor\]\] 2 name: 'tip_w' is used by another sensor"),
    ({"patch.1.start": "85.05 mm", "patch.1.end": "99.99 mm"}, r"\[\[patch\]\] 2 end: .* closer than L/1000"),
])  # fmt: skip
def test_bad_patches_and_sensors_are_refused_naming_the_key(edits, message):
    with pytest.raises(ProblemError, match=message):
        problem_from_dict(_file(**edits))


def test_patches_and_a_full_length_treatment_are_refused_together():
    data = _file()
    full = read_toml_file(bundled_problem_path("thesis_table1"), "problem")
    data["core"], data["constraining_layer"] = full["core"], full["constraining_layer"]
    with pytest.raises(ProblemError, match=r"\[\[patch\]\]: give \[core\] \+ \[constraining_layer\]"):
        problem_from_dict(data)


def test_the_bundled_two_patch_problem_reads_as_documented():
    p = load_problem("cantilever_two_patches")
    assert [(pa.start, pa.end) for pa in p.patches] == [(0.0, 0.03), (0.055, 0.085)]
    assert [pa.constraining_layer.root for pa in p.patches] == ["clamped", "free"]  # at the wall: clamped
    assert p.sensors == (Sensor("displacement", 0.1, "tip_w"), Sensor("displacement", 0.085, "w_85"))
    assert p.has_treatment


# -- statics: Galerkin, exact and the state space's DC gain ---------------------------------------------
@pytest.mark.parametrize("patch", [0, 1])
def test_static_tip_deflection_per_patch_strain_three_ways(patch):
    """w(L) per unit strain of one patch: the Galerkin statics K q = B, the exact transfer-matrix
    solution (tests/test_patches_exact.py checks it further) and -C A^-1 B of the state space, 1e-8.

    At n = 8 (Galerkin statics 3e-10 off the exact solution). The state space's DC gain is
    6e-10 off there, and its round-off grows with n on a patch model (8e-9 at 10 and 12, against
    1e-15 for the full-length model's state space): noticed, not yet cured."""
    from acld_opt.physics import exact

    p = load_problem("cantilever_two_patches")
    m = build_model(p, 8)
    col = m.input_matrix((f"strain_{patch + 1}",))[:, 0]
    galerkin = float(m.field_rows("w", L)[0] @ np.linalg.solve(m.stiffness, col))
    strains = np.zeros(len(p.patches))
    strains[patch] = 1.0
    ref = float(exact.static_response(p, strain=strains, x=[L]).w[0].real)
    ss = state_space(m, (f"strain_{patch + 1}",))
    C, D, _ = ss.output("tip_w")
    dc = float(-C @ np.linalg.solve(ss.A, ss.B[:, 0]) + D[0])
    assert galerkin == pytest.approx(ref, rel=3e-9)
    assert dc == pytest.approx(ref, rel=1e-8)


def test_elongation_output_is_collocated_with_its_patch_strain():
    """b E1 h1 times the elongation row is the strain column: y_k = elongation_rate_k is the output
    collocated with strain_k (the generalised force of a unit strain is b E1 h1 d(elongation)/dq).

    Its eps' term E: the massless, undamped axial field answers a strain at once, while w and the slip
    (a state: the core's damping) cannot move in an instant. With w = s = 0, u1 = u3 and the axial force
    N = K3 u3' + K1 (u3' - eps_k) on patch k (K3 u3' elsewhere) is constant, zero at the free tip; so u3'
    = K1 eps_k / (K1 + K3) on patch k, 0 elsewhere, and a unit step of strain_k stretches patch k at
    once by E_kk = K1 (end_k - start_k) / (K1 + K3) and the other patch not at all (K1 = E1 h1, K3 = E3 h3)."""
    p = load_problem("cantilever_two_patches")
    m = build_model(p, 8)
    ss = state_space(m, ("strain_1", "strain_2"))
    for k in (1, 2):
        rq, _ = ss.output_rows(f"elongation_{k}")
        cl = p.patches[k - 1].constraining_layer
        col = m.input_matrix((f"strain_{k}",))[:, 0]
        np.testing.assert_allclose(m.params["b"] * cl.youngs_modulus * cl.thickness * rq, col, rtol=0,
                                   atol=1e-12 * np.abs(col).max())
    _, _, E = ss.outputs(("elongation_rate_1", "elongation_rate_2"))
    K3 = p.base.youngs_modulus * p.base.thickness
    K1 = [pa.constraining_layer.youngs_modulus * pa.constraining_layer.thickness for pa in p.patches]
    ref = np.diag([k1 * (pa.end - pa.start) / (k1 + K3) for k1, pa in zip(K1, p.patches)])
    assert ref[0, 0] == pytest.approx(3.9648e-3, rel=1e-4)  # 63e9 0.625e-3 x 0.03 / (63e9 0.625e-3 + 206.85e9 1.25e-3)
    # Round-off (piecewise-linear u3 is in the basis): achieved 3.3e-16 of E_11 at n = 8 (6.6e-16 at 6 and
    # 16); the condensed axial block has cond 34 (cond eps = 7e-15). Bar 1e-13.
    np.testing.assert_allclose(E, ref, rtol=0, atol=1e-13 * ref.max())
    with pytest.raises(ValueError, match="elongation_k"):
        ss.output_rows("elongation_3")


def test_replace_reaches_into_patches():
    p = load_problem("cantilever_two_patches")
    q = p.replace(**{"patch.2.start": 0.05, "patch.1.core.thickness": 0.5e-3})
    assert q.patches[1].start == 0.05 and q.patches[0].core.thickness == 0.5e-3
    assert p.patches[1].start == 0.055  # the original is unchanged
    with pytest.raises(ProblemError, match=r"\[\[patch\]\] 2 start: overlaps patch 1"):
        p.replace(**{"patch.2.start": 0.02})
    with pytest.raises(ProblemError, match=r"patch.3.start: name a patch as patch.<k>.<key>, k from 1 to 2"):
        p.replace(**{"patch.3.start": 0.02})
    with pytest.raises(ProblemError, match=r"patch.1.colour"):
        p.replace(**{"patch.1.colour": 1})


def test_direct_frequency_response_of_a_patch_beam_matches_the_exact_solution():
    """acld-opt frf on the two-patch beam: each patch's Kelvin-Voigt core at every frequency, against the
    exact segment solution given the same moduli (achieved 2.2e-12)."""
    from acld_opt.analysis.frf import frf_response

    r = frf_response(load_problem("cantilever_two_patches"), np.linspace(10.0, 2000.0, 50))
    assert r.reference_frequencies_hz.size == 5
    assert r.reference_error < 2e-11
