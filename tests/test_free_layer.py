"""Structural damping of the base ([base] loss_factor) and a free (unconstrained) damping layer
([free_layer], Oberst): the Galerkin model against closed forms and the exact transfer-matrix solution."""

import dataclasses

import numpy as np
import pytest

from acld_opt.analysis.modal import eigenvalue_sensitivity, modal_analysis
from acld_opt.physics import exact
from acld_opt.physics.model import build_model
from acld_opt.problem import ProblemError, load_problem, problem_from_dict

E3, H3 = 206.85e9, 1.25e-3  # the thesis's steel base


def _bare(supports="clamped-free", eta3=0.0, free=None):
    d = {"problem": {"name": "free-layer test"},
         "beam": {"length": "0.1 m", "width": "0.025 m", "supports": supports},
         "base": {"thickness": f"{H3} m", "youngs_modulus": f"{E3} Pa", "density": "8000 kg/m^3",
                  "loss_factor": eta3}}  # fmt: skip
    if free is not None:
        e, h, eta2 = free
        d["free_layer"] = {"thickness": f"{h * H3} m", "youngs_modulus": f"{e * E3} Pa", "density": "1000 kg/m^3",
                           "loss_factor": eta2}  # fmt: skip
    return problem_from_dict(d)


# -- 1. the base's structural damping ------------------------------------------------------------
def test_default_base_loss_is_zero_and_bundled_matrices_unchanged():
    p = load_problem("thesis_table1")
    assert p.base.loss_factor == 0.0
    m = build_model(p, 10)
    assert not m.has_layer_loss
    # complex_stiffness is exactly the core-only K* without layer loss
    np.testing.assert_array_equal(m.complex_stiffness(), m.stiffness + 1j * m.params["eta"] * m.matrices["K_shear"])
    # K_base is the base's part of K_ext + K_bend: with E1 = 0 and G2 = 0 the rest vanishes
    rest = m.with_parameters(E1=0.0, G2=0.0)
    np.testing.assert_allclose(rest.matrices["K_base"], rest.matrices["K_ext"] + rest.matrices["K_bend"],
                               rtol=0, atol=1e-12 * np.abs(rest.matrices["K_base"]).max())  # fmt: skip


def test_bare_beam_uniform_structural_damping_closed_form():
    # Closed form: E3 (1 + i eta3) scales the whole stiffness of a homogeneous beam (the tip body adds
    # mass only), so lambda_n = omega_n^2 (1 + i eta3) and eta_n = eta3 for every mode.
    # Achieved: Galerkin 2e-13, exact 4e-18 (plump_aluminium, tip body); bar 1e-10.
    for p in (_bare(eta3=0.01), load_problem("plump_aluminium").replace(**{"base.loss_factor": 0.01})):
        g = modal_analysis(build_model(p), 5)
        e = exact.natural_frequencies(p, 5)
        np.testing.assert_allclose(g.loss_factors, 0.01, rtol=0, atol=1e-10)
        np.testing.assert_allclose(e.loss_factors, 0.01, rtol=0, atol=1e-10)
        undamped = exact.natural_frequencies(p.replace(**{"base.loss_factor": 0.0}), 5)
        np.testing.assert_allclose(e.eigenvalues, undamped.eigenvalues * (1 + 0.01j), rtol=1e-12)


def test_treated_beam_with_base_damping_galerkin_vs_exact():
    # The thesis beam with eta3 = 0.01 beside the core's eta = 1.5: achieved 8e-11 (loss factors),
    # 5e-9 (frequencies, mode 5); bar 1e-6.
    p = load_problem("thesis_table1").replace(**{"base.loss_factor": 0.01})
    g = modal_analysis(build_model(p), 5)
    e = exact.natural_frequencies(p, 5)
    np.testing.assert_allclose(g.loss_factors, e.loss_factors, rtol=1e-6)
    np.testing.assert_allclose(g.frequencies_hz, e.frequencies_hz, rtol=1e-6)
    # the base's loss adds damping to every mode
    e0 = exact.natural_frequencies(p.replace(**{"base.loss_factor": 0.0}), 5)
    assert np.all(e.loss_factors > e0.loss_factors)


def test_eigenvalue_sensitivity_to_eta3():
    # d lambda / d eta3 = i lambda_0 for the bare beam (lambda = lambda_0 (1 + i eta3)).
    m = build_model(_bare(eta3=0.01))
    lam = modal_analysis(m, 3).eigenvalues
    d = eigenvalue_sensitivity(m, "eta3", 3)
    np.testing.assert_allclose(d, 1j * lam / (1 + 0.01j), rtol=1e-9)


# -- 2. the free damping layer (Oberst) ----------------------------------------------------------
def _oberst(e, h):
    """Oberst's eta / eta2 of a free layer, e = E2/E1, h = h2/h1 (layer 1 the base)."""
    return e * h * (3 + 6 * h + 4 * h**2 + 2 * e * h**3 + e**2 * h**4) / (
        (1 + e * h) * (1 + 4 * e * h + 6 * e * h**2 + 4 * e * h**3 + e**2 * h**4))  # fmt: skip


def _composite_d(E1, h1, E2, h2):
    """Bending stiffness per width of the bonded pair about its neutral axis, D1 + D2 + d^2 K1 K2/(K1 + K2)."""
    d = (h1 + h2) / 2
    return E1 * h1**3 / 12 + E2 * h2**3 / 12 + d * d * E1 * h1 * E2 * h2 / (E1 * h1 + E2 * h2)


@pytest.mark.parametrize("e,h", [(1e-2, 1.0), (1e-3, 2.0), (0.05, 0.5)])
def test_oberst_formula_is_the_first_order_loss_of_the_composite(e, h):
    # Derivation check: to first order in eta2, eta = eta2 (E2/D) dD/dE2 (complex step), which is
    # Oberst's closed form; the exact complex D* = D(E2 (1 + i eta2)) differs at O(eta2^2).
    E2 = e * E3
    dlnD = _composite_d(E3, H3, E2 * (1 + 1e-30j), h * H3).imag / 1e-30 / _composite_d(E3, H3, E2, h * H3)
    assert dlnD == pytest.approx(_oberst(e, h), rel=1e-13)


@pytest.mark.parametrize("supports", ["clamped-free", "pinned-pinned", "clamped-clamped"])
@pytest.mark.parametrize("e,h", [(1e-2, 1.0), (1e-3, 2.0), (0.05, 0.5)])
def test_free_layer_against_oberst_and_exact(supports, e, h):
    eta2 = 0.1
    p = _bare(supports, free=(e, h, eta2))
    g = modal_analysis(build_model(p), 5)
    x = exact.natural_frequencies(p, 5)
    # Galerkin (u3 field + w, no condensation) vs exact (the axial equation condensed, N = 0):
    # achieved 5e-10 (loss factors), 8e-8 (frequencies, clamped-clamped mode 5); bar 1e-6.
    np.testing.assert_allclose(g.loss_factors, x.loss_factors, rtol=1e-6)
    np.testing.assert_allclose(g.frequencies_hz, x.frequencies_hz, rtol=1e-6)
    # The complex composite without the small-loss assumption: eta_n = Im D*/Re D* for every mode
    # (a uniform beam, no tip body: only D is complex). Achieved 5e-10 (Galerkin); bar 5e-9.
    Dc = _composite_d(E3, H3, e * E3 * (1 + 1j * eta2), h * H3)
    np.testing.assert_allclose(g.loss_factors, Dc.imag / Dc.real, rtol=5e-9)
    np.testing.assert_allclose(x.loss_factors, Dc.imag / Dc.real, rtol=1e-10)
    # Oberst's closed form assumes a loss small enough for first order in eta2 (and, as printed, an
    # elastic base, pure bending of a uniform beam and perfect bond, which the model shares): the
    # O(eta2^2) remainder is 1.1e-5 relative at eta2 = 0.1 for every mode and support (1.1e-3 at
    # eta2 = 1); bar 1.2e-4.
    np.testing.assert_allclose(g.loss_factors, eta2 * _oberst(e, h), rtol=1.2e-4)


def test_free_layer_remainder_is_second_order_in_its_loss():
    # Galerkin / Oberst - 1 scales as eta2^2: 1.1e-7 at eta2 = 1e-2, 1.1e-3 at eta2 = 1. Not below
    # eta2 = 1e-2: at 1e-3 the remainder (1e-9) is within 100x of the loss factor's round-off (a
    # complex eigenvalue's imaginary part to ~1e-11 relative), and one build gave a ratio of 90.
    # The eta2^4 term moves the ratios by ~1 % at eta2 = 0.1.
    etas = (1e-2, 3e-2, 1e-1)
    errs = []
    for eta2 in etas:
        g = modal_analysis(build_model(_bare(free=(1e-2, 1.0, eta2))), 3)
        errs.append(abs(g.loss_factors[0] / (eta2 * _oberst(1e-2, 1.0)) - 1))
    for (e0, e1), (r0, r1) in zip(zip(etas, etas[1:]), zip(errs, errs[1:])):
        assert r1 / r0 == pytest.approx((e1 / e0) ** 2, rel=0.05)


def test_free_layer_matrices_split():
    m = build_model(_bare(eta3=0.002, free=(1e-2, 1.0, 0.1)), 10)
    assert m.fields == ("w", "u3")
    total = m.matrices["K_ext"] + m.matrices["K_bend"]
    np.testing.assert_allclose(m.matrices["K_base"] + m.matrices["K_free"], total, rtol=0,
                               atol=1e-12 * np.abs(total).max())  # fmt: skip
    # the losses add by strain-energy share (to first order): eta = eta3 (1 - s) + etaf s, s = Oberst's
    # eta/eta2 (D is homogeneous of degree 1 in (E3, Ef)); achieved 1e-5 relative, bar 1e-4
    s_f = _oberst(1e-2, 1.0)
    g = modal_analysis(m, 1).loss_factors[0]
    assert g == pytest.approx(0.002 * (1 - s_f) + 0.1 * s_f, rel=1e-4)


def test_free_layer_problem_file_and_rules(tmp_path):
    f = tmp_path / "oberst.toml"
    f.write_text('[problem]\nname = "oberst"\n[beam]\nlength = "0.1 m"\nwidth = "0.025 m"\n'
                 '[base]\nthickness = "1.25 mm"\nyoungs_modulus = "206.85 GPa"\ndensity = "8 g/cm^3"\n'
                 'loss_factor = 0.001\n[free_layer]\nthickness = "1.25 mm"\nyoungs_modulus = "2 GPa"\n'
                 'density = "1.2 g/cm^3"\nloss_factor = 0.1\n')  # fmt: skip
    p = load_problem(f)
    assert p.free_layer.youngs_modulus == pytest.approx(2e9) and p.base.loss_factor == 0.001
    with pytest.raises(ProblemError, match=r"\[free_layer\]: not with an \[actuator\]"):
        dataclasses.replace(load_problem("plump_steel"), free_layer=p.free_layer).replace()
    with pytest.raises(ProblemError, match=r"\[base\] loss_factor"):
        p.replace(**{"base.loss_factor": 5.0})
    with pytest.raises(ProblemError, match=r"\[free_layer\] loss_factor"):
        p.replace(**{"free_layer.loss_factor": -0.1})
    with pytest.raises(ProblemError, match=r"\[free_layer\] loss_factor: missing"):
        f.write_text(f.read_text().replace("loss_factor = 0.1\n", ""))
        load_problem(f)


def test_studies_refuse_layer_loss_until_the_batched_modes_take_it():
    from acld_opt.study.spec import study_from_dict

    with pytest.raises(ProblemError, match=r"\[parameters\] base.loss_factor"):
        study_from_dict({"study": {"problem": "thesis_table1"}, "parameters": {"base.loss_factor": [0.0, 0.01]}})
    with pytest.raises(ProblemError, match=r"\[study\] problem"):
        study_from_dict({"study": {"problem": _bare(free=(1e-2, 1.0, 0.1))}, "parameters": {"beam.length": [0.1]}})


def test_direct_frf_includes_the_layer_losses():
    """The direct frequency response against the exact harmonic solution, both with a lossy base
    (the exact reference takes E3 (1 + i eta3) in its ODE; the Galerkin side adds i eta3 K_base)."""
    import numpy as np

    from acld_opt import load_problem
    from acld_opt.analysis.frf import frf_response

    for name, band in (("thesis_table1", (20.0, 2000.0)), ("plump_steel", (2.0, 200.0))):
        p = load_problem(name).replace(**{"base.loss_factor": 0.02})
        r = frf_response(p, np.linspace(*band, 7), reference_points=5)
        assert r.reference_error < 4e-11  # achieved 3.8e-12 (treated), 1.2e-14 (bare)


def test_time_domain_models_refuse_a_constant_layer_loss():
    """A hysteretic (constant) loss factor has no causal time-domain form: the state space refuses
    it by key rather than dropping it silently; the CLI says so in one line."""
    import pytest

    from acld_opt import load_problem
    from acld_opt.physics.model import build_model
    from acld_opt.physics.statespace import state_space
    from acld_opt.problem import ProblemError

    p = load_problem("thesis_table1").replace(**{"base.loss_factor": 0.01})
    with pytest.raises(ProblemError, match=r"\[base\] loss_factor"):
        state_space(build_model(p), ("strain", "point_force"))


# -- 3. a free layer with a frequency-dependent material ([free_layer] material) -------------------
def _material_layer(supports="clamped-free", **layer):
    d = {"problem": {"name": "material free layer"},
         "beam": {"length": "0.1 m", "width": "0.025 m", "supports": supports},
         "base": {"thickness": f"{H3} m", "youngs_modulus": f"{E3} Pa", "density": "8000 kg/m^3"},
         "free_layer": {"thickness": "1.25 mm", **layer}}  # fmt: skip
    return problem_from_dict(d)


@pytest.mark.parametrize("supports", ["clamped-free", "pinned-pinned"])
def test_material_free_layer_nonlinear_modes_galerkin_against_exact(supports):
    # The bundled sdll151 elastomer (a Young's modulus table, 1-1500 Hz) as a free layer: each mode
    # with E*(omega_n) at its own frequency. Galerkin (n = 20) against the exact NEP, achieved: eigenvalues
    # 2.1e-15 (clamped-free; 2.7e-11 at n = 16) and 1.8e-13 (pinned-pinned), loss factors 1.5e-14 and
    # 3.5e-12; pinned-pinned the same at n = 16 and 24 (not the Ritz truncation: where the exact
    # self-consistency iteration stops, well inside its 1e-10). Bars 10x the worst, 2e-12 and 4e-11 (were
    # 1e-6). The modulus is the table's at
    # omega_n = sqrt(Re lambda_n) (to 6e-12 in both; bar the documented self-consistency 1e-10 in omega,
    # |d ln E / d ln omega| < 1 here). Mode 1's loss factor differs from the nominal-modulus one by 1.2 %
    # (clamped-free) and 0.4 % (pinned-pinned).
    import warnings

    from acld_opt.analysis.modal import nonlinear_modes

    p = _material_layer(supports, material="sdll151-elastomer")
    assert p.free_layer.frequency_dependent and p.free_layer.density == 1200.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the table ends at 1500 Hz: modes above hold its end value
        gal = nonlinear_modes(build_model(p, 20), 5)
        ref = exact.natural_frequencies(p, 5)
        for res in (gal, ref):
            assert res.converged.all()
            E = p.free_layer.modulus(np.sqrt(res.eigenvalues.real))
            assert np.max(np.abs(res.core_modulus / E - 1)) < 1e-10  # achieved 6e-12
    np.testing.assert_allclose(gal.eigenvalues, ref.eigenvalues, rtol=2e-12)  # achieved 1.8e-13
    np.testing.assert_allclose(gal.loss_factors, ref.loss_factors, rtol=4e-11)  # achieved 3.5e-12
    # the modulus at the mode's own frequency is not the nominal one
    nominal = modal_analysis(build_model(p, 20), 1).loss_factors[0]
    assert abs(gal.loss_factors[0] / nominal - 1) > 1e-3


def test_flat_table_free_layer_equals_the_constant_layer():
    # A table whose rows are all 200 MPa, eta 0.5 is the constant Ef (1 + i etaf) at every frequency:
    # the nonlinear eigenproblem must return the constant layer's modes (Galerkin achieved 0,
    # exact 1.1e-15; bar 1e-12).
    from acld_opt.analysis.modal import nonlinear_modes

    flat = {"model": "table", "quantity": "young", "poisson_ratio": 0.45, "frequency": ["1 Hz", "10 kHz"],
            "storage": ["200 MPa", "200 MPa"], "loss_factor": [0.5, 0.5]}  # fmt: skip
    table = _material_layer(modulus=flat, density="1200 kg/m^3")
    const = _material_layer(youngs_modulus="200 MPa", loss_factor=0.5, density="1200 kg/m^3")
    assert table.free_layer.frequency_dependent and not const.free_layer.frequency_dependent
    b = nonlinear_modes(build_model(table, 16), 5)
    assert b.converged.all()
    np.testing.assert_allclose(b.eigenvalues, modal_analysis(build_model(const, 16), 5).eigenvalues, rtol=1e-12)
    eb = exact.natural_frequencies(table, 4)
    assert eb.converged.all()
    np.testing.assert_allclose(eb.eigenvalues, exact.natural_frequencies(const, 4).eigenvalues, rtol=1e-12)


def test_material_free_layer_direct_frf_against_exact():
    # K_free scaled by E*(omega)/Ef at every frequency against the exact harmonic solution with the
    # composite D at E*(omega): achieved 1e-13; bar 1e-11.
    from acld_opt.analysis.frf import frf_response

    p = _material_layer(material="sdll151-elastomer")
    r = frf_response(p, np.linspace(5.0, 1400.0, 60), n_modes=16, reference_points=6)
    assert r.reference_frequencies_hz.size == 6 and r.reference_error < 1e-11


def test_material_free_layer_rules():
    assert _material_layer(material="deltane-350", poisson_ratio=0.49).free_layer.modulus(100.0) == pytest.approx(
        2 * 1.49 * _material_layer(material="deltane-350", poisson_ratio=0.49).free_layer.material.shear_modulus(100.0))
    with pytest.raises(ProblemError, match=r"\[free_layer\] poisson_ratio: required with material 'deltane-350'"):
        _material_layer(material="deltane-350")
    with pytest.raises(ProblemError, match=r"\[free_layer\] poisson_ratio: only with a shear-modulus material"):
        _material_layer(material="sdll151-elastomer", poisson_ratio=0.3)
    with pytest.raises(ProblemError, match=r"\[free_layer\] youngs_modulus: not with a material"):
        _material_layer(material="sdll151-elastomer", youngs_modulus="1 GPa")
    with pytest.raises(ProblemError, match=r"\[free_layer\] temperature: needs a material"):
        _material_layer(youngs_modulus="1 GPa", loss_factor=0.1, density=1000, temperature=300)
    with pytest.raises(ProblemError, match=r"\[free_layer\] density: missing"):
        _material_layer(modulus={"model": "constant", "storage": "1 GPa", "loss_factor": 0.1})


# -- 4. a free layer under a constrained layer ------------------------------------------------------
def _treated_with_free_layer(supports="clamped-free", nu=None, shear_modulus="0.35 MPa", loss_factor=1.5,
                             layer=("1.25 mm", "2 GPa", 0.3), **cl):  # fmt: skip
    """The thesis beam with a free layer (thickness, Ef, etaf) on the base's other face."""
    import copy
    import tomllib
    from pathlib import Path

    d = tomllib.loads((Path(__file__).resolve().parent.parent / "problems" / "thesis_table1.toml").read_text())
    d = copy.deepcopy(d)
    d["core"].update(shear_modulus=shear_modulus, loss_factor=loss_factor)
    if nu is not None:
        d["core"]["poisson_ratio"] = nu
    d["free_layer"] = {"thickness": layer[0], "youngs_modulus": layer[1], "density": "1200 kg/m^3",
                       "loss_factor": layer[2]}  # fmt: skip
    if supports != "clamped-free":
        d["beam"]["supports"] = supports
        d.pop("excitation")
        if supports == "pinned-pinned":
            cl = {"root": "free", "tip": "free"}
    d["constraining_layer"].update(cl)
    return problem_from_dict(d)


@pytest.mark.parametrize("supports,nu,cl", [("clamped-free", None, {}), ("clamped-free", 0.45, {"root": "free", "tip": "tied"}),
                                            ("pinned-pinned", None, {}), ("clamped-clamped", 0.45, {})])  # fmt: skip
def test_free_layer_under_a_constrained_layer_galerkin_against_exact(supports, nu, cl):
    # The free layer on the base's other face (z < 0) of an ACLD beam, with a shear-only or a
    # Young's core (E2 = 2.9 G2, G2 = 20 MPa). Achieved (n = 20) at most 4e-10 (frequencies and
    # loss factors); bar 1e-6. The layer moves the loss factors by 8 % to 900 % (at least 8 %:
    # clamped-free, shear-only core), far beyond the bar.
    p = _treated_with_free_layer(supports, nu, "20 MPa" if nu else "0.35 MPa", 0.5 if nu else 1.5, **cl)
    gal = modal_analysis(build_model(p, 20), 5)
    ref = exact.natural_frequencies(p, 5)
    np.testing.assert_allclose(gal.frequencies_hz, ref.frequencies_hz, rtol=1e-6)
    np.testing.assert_allclose(gal.loss_factors, ref.loss_factors, rtol=1e-6)
    thin = p.replace(**{"free_layer.youngs_modulus": 1e3, "free_layer.thickness": 1e-7, "free_layer.loss_factor": 0.0})
    assert np.min(np.abs(ref.loss_factors / exact.natural_frequencies(thin, 5).loss_factors - 1)) > 0.05


def test_free_layer_under_a_stiff_core_approaches_the_bonded_four_layer_beam():
    # Static dw(L)/d eps with a shear-only core: the departure from the perfectly bonded beam is
    # 1/G2 (5.75e-4 at 2 GPa, 5.75e-5 at 20 GPa), so the Richardson extrapolation c(20) + (c(20) -
    # c(2))/9 is the bonded limit. Closed form: strain e0 - z w'' in layer, piezo (z = h), base
    # (z = 0), free layer (z = -(h3 + hf)/2); N = M = 0 give w'' (as in tests/test_core_stiffness.py).
    # Achieved: 2.4e-11 from the closed form; bar 3e-10. The same layer on the core's side
    # (z = +(h3 + hf)/2) would give a closed form 24 % away, the layer left out 110 %.
    def c(G):
        return exact.tip_strain_sensitivity(_treated_with_free_layer(shear_modulus=G, loss_factor=0.0,
                                                                     layer=("1.25 mm", "70 GPa", 0.0)))  # fmt: skip

    p = _treated_with_free_layer(layer=("1.25 mm", "70 GPa", 0.0))
    b, core, cl, fl = p.base, p.core, p.constraining_layer, p.free_layer

    def bonded(zf):
        h = core.thickness + (cl.thickness + b.thickness) / 2
        K = np.array([cl.youngs_modulus * cl.thickness, b.youngs_modulus * b.thickness, fl.youngs_modulus * fl.thickness])
        z = np.array([h, 0.0, zf])
        own = (cl.youngs_modulus * cl.thickness**3 + b.youngs_modulus * b.thickness**3
               + fl.youngs_modulus * fl.thickness**3) / 12  # fmt: skip
        _, curvature = np.linalg.solve([[K.sum(), -K @ z], [-K @ z, K @ z**2 + own]], [K[0], -K[0] * h])
        return curvature * p.beam.length**2 / 2

    c2, c20 = c(2e9), c(2e10)
    limit = c20 + (c20 - c2) / 9
    d = (b.thickness + fl.thickness) / 2
    assert abs(limit / bonded(-d) - 1) < 3e-10
    assert abs(bonded(d) / bonded(-d) - 1) > 0.2
    # Galerkin statics with the layer (n = 40) against the exact at 20 GPa: achieved 2e-11, bar 2e-10
    q20 = _treated_with_free_layer(shear_modulus="20 GPa", loss_factor=0.0, layer=("1.25 mm", "70 GPa", 0.0))
    m = build_model(q20, 40)
    q = np.linalg.solve(m.stiffness, m.input_matrix(("strain",))[:, 0])
    assert abs(m.field_rows("w", q20.beam.length)[0] @ q / c20 - 1) < 2e-10


def test_free_layer_under_a_core_refuses_a_material():
    with pytest.raises(ProblemError, match=r"\[free_layer\] material: a free layer under a \[core\]"):
        load_problem("thesis_table1").replace(free_layer=_material_layer(material="sdll151-elastomer").free_layer)


def test_free_layer_under_a_core_direct_frf_against_exact():
    # A Young's core (Kelvin-Voigt, as the thesis file's) with a lossy free layer under the base:
    # the direct frequency response against the exact harmonic solution, achieved 1.8e-13; bar 2e-12.
    from acld_opt.analysis.frf import frf_response

    p = _treated_with_free_layer(nu=0.45, shear_modulus="20 MPa", loss_factor=0.5)
    r = frf_response(p, np.linspace(10.0, 3000.0, 40), n_modes=20, reference_points=6)
    assert r.reference_error < 2e-12
