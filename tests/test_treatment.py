"""Designing the treatment (``acld_opt.control.treatment``, ``acld-opt treatment``).

References: central finite differences of fresh eigen solves (the AD eigenvalue derivatives), the
model's own per-parameter AD sensitivities (the one-Jacobian derivative helper), a brute-force grid
independent of the design's check slices (the passive optimum), a fresh ``build_model`` +
``complex_modes`` of the optimal problem (the reported loss factors), and the command's refusals.
"""

from pathlib import Path

import numpy as np
import pytest

from acld_opt import load_problem
from acld_opt.cli import main
from acld_opt.control import treatment as tr
from acld_opt.physics.eigen import complex_modes
from acld_opt.physics.model import build_model

ROOT = Path(__file__).resolve().parent.parent
TWO = str(ROOT / "problems" / "cantilever_two_patches.toml")


@pytest.fixture(scope="module")
def two():
    return load_problem(TWO)


@pytest.fixture(scope="module")
def passive(two):
    """The default passive design of the bundled two-patch problem (every quantity varied)."""
    return tr.design_treatment(two, tr.TreatmentSettings())


def test_matrix_derivatives_equal_the_models_sensitivities(two):
    # Second method: BeamModel.matrix_sensitivities (one AD column per call, its own scaling code).
    model = build_model(two)
    names = ("start_2", "end_2", "end_1", "h2_1", "h1_2")
    d = tr.matrix_derivatives(model, names)
    for p in names:
        s = model.matrix_sensitivities(p)
        K = s["K_ext"] + s["K_bend"] + s["K_shear"] + 1j * sum(model.params[f"eta_{k}"] * s[f"K_shear_{k}"] for k in (1, 2))
        assert np.allclose(d[p]["M"], s["M"], rtol=0, atol=1e-14 * np.abs(s["M"]).max())
        assert np.allclose(d[p]["K"], K, rtol=0, atol=1e-13 * np.abs(K).max())


def test_ad_gradients_of_frequency_and_loss_factor_against_central_differences(two):
    """d f_i and d eta_i (modes 1..3) by the AD eigenvalue derivative against central differences
    of fresh eigen solves, for patch start and length and both thicknesses: within 1e-5 relative."""
    space = tr.design_space(two, tr.TreatmentSettings())
    obj = tr.PassiveObjective(build_model(two), space, tr.TreatmentSettings())
    x0 = space.x0.copy()
    pt = obj.point(x0)
    dF, dE = pt.frequency_gradient()[:3], pt.loss_factor_gradient()[:3]
    assert {q for _, q in space.variables} == {"start", "length", "core", "constraining"}
    for j, (k, q) in enumerate(space.variables):
        # step 1e-4 of the scale: the FD error is smallest there (achieved <= 5e-7 for every variable;
        # at 1e-6 round-off in the eigen solves gives 5e-5)
        h = 1e-4 * (two.beam.length if q in ("start", "length") else x0[j])
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        p, m = obj.point(xp, gradient=False), obj.point(xm, gradient=False)
        fd_f = (p.frequencies_hz[:3] - m.frequencies_hz[:3]) / (2 * h)
        fd_e = (p.loss_factors[:3] - m.loss_factors[:3]) / (2 * h)
        # relative to the largest of the three (a mode insensitive to one variable has a tiny derivative)
        assert np.max(np.abs(dF[:, j] - fd_f)) <= 1e-5 * np.max(np.abs(fd_f)), (k, q, dF[:, j], fd_f)
        assert np.max(np.abs(dE[:, j] - fd_e)) <= 1e-5 * np.max(np.abs(fd_e)), (k, q, dE[:, j], fd_e)


def test_a_patch_at_the_wall_keeps_its_start(two):
    space = tr.design_space(two, tr.TreatmentSettings())
    assert (1, "start") not in space.variables and (1, "length") in space.variables
    assert space.geometry(space.x0)["start_1"] == 0.0


def test_passive_optimum_improves_the_start_and_meets_the_constraints(passive):
    r = passive
    assert r.success, r.status
    assert r.objective_opt > r.objective_start
    assert r.space.feasible(r.x_opt, slack=1e-9)
    assert r.space.mass(r.x_opt) <= r.space.mass_budget * (1 + 1e-9)
    assert r.grid_check["passed"] and r.grid_check["best_grid"] <= r.objective_opt * (1 + tr.GRID_TOLERANCE)


def test_reported_loss_factors_equal_a_fresh_model_at_the_optimum(passive):
    r = passive
    fresh = build_model(r.optimal_problem, r.n_modes)
    lam, _ = complex_modes(fresh.matrices["M"], fresh.complex_stiffness(), 3)
    # achieved 7e-10, 2e-11, 2.1e-7 (frequencies 3e-10 .. 2.8e-8, bar 2e-7): the fresh build picks its own per-segment degrees for the optimal
    # geometry (physics.piecewise.segment_deficit), the optimiser kept the start's, so the two differ by
    # the discretisation error at this n (converged_n_modes: 1e-5 between n and n + 2); bar 2e-6
    assert np.allclose(r.cases["optimum"]["loss_factors"], lam.imag / lam.real, rtol=2e-6, atol=0)
    assert np.allclose(r.cases["optimum"]["frequencies_hz"], np.sqrt(lam.real) / (2 * np.pi), rtol=2e-7, atol=0)
    geo = [(pa.start, pa.end, pa.core.thickness, pa.constraining_layer.thickness) for pa in r.optimal_problem.patches]
    assert np.allclose(geo, [(d["start"], d["end"], d["core_thickness"], d["constraining_thickness"])
                             for d in r.space.describe(r.x_opt)], rtol=0, atol=1e-15)  # fmt: skip


def test_passive_optimum_is_not_beaten_by_an_independent_grid(two):
    """One patch moved (patch 2's start and length, thicknesses fixed, the start's mass as budget):
    no point of a 17 x 17 grid over the whole feasible square beats the optimum (beyond 1e-9)."""
    settings = tr.TreatmentSettings(vary=("start", "length"), modes=(2,), grid=5)
    r = tr.design_treatment(two, settings)
    assert r.success, r.status
    space = r.space
    i_s, i_l = space.variables.index((2, "start")), space.variables.index((2, "length"))
    best = -np.inf
    for s in np.linspace(space.lower[i_s], space.upper[i_s], 17):
        for length in np.linspace(space.lower[i_l], space.upper[i_l], 17):
            x = r.x_opt.copy()
            x[i_s], x[i_l] = s, length
            if not space.feasible(x):
                continue
            m = build_model(space.problem, r.n_modes).with_parameters(**space.geometry(x))
            lam, _ = complex_modes(m.matrices["M"], m.complex_stiffness(), 2)
            best = max(best, lam[1].imag / lam[1].real)
    assert np.isfinite(best)
    assert best <= r.objective_opt * (1 + 1e-9), (best, r.objective_opt)


def test_full_coverage_and_bare_beam_are_reported(passive):
    c = passive.cases
    assert set(c) == {"start", "optimum", "full_coverage", "bare_beam"}
    assert c["bare_beam"]["mass"] == 0 and max(abs(e) for e in c["bare_beam"]["loss_factors"]) < 1e-12
    # full coverage: patch 1's layers over [0, L]: b L (rho1 h1 + rho2 h2) = 0.025 * 0.1 * 8000 * 0.875e-3 kg
    assert c["full_coverage"]["mass"] == pytest.approx(0.025 * 0.1 * 8000 * 0.875e-3, rel=1e-12)


def test_settings_refuse_bad_values():
    for bad, name in (({"objective": "x"}, "objective"), ({"modes": (0,)}, "modes"),
                      ({"modes": (1, 2), "weights": (1.0,)}, "modes"), ({"vary": ("width",)}, "vary"),
                      ({"core_bounds": (2e-4, 1e-4)}, "core_bounds"), ({"grid": 2}, "grid"),
                      ({"mass_budget": -1.0}, "mass_budget"), ({"min_segment": 0.3}, "min_segment")):  # fmt: skip
        with pytest.raises(ValueError, match=name):
            tr.TreatmentSettings(**bad)


def _refused(capsys, code, *args, names):
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert rc == code, err
    assert "Traceback" not in err + out
    assert len(lines) == 1 and lines[0].startswith("acld-opt: error: ") and names in lines[0], err


@pytest.mark.parametrize("args, names", [
    (("--grid", "2"), "--grid"), (("--vary", "width"), "--vary"), (("--modes", "0"), "--modes"),
    (("--modes", "1:-1"), "--modes"), (("--core-thickness", "2e-4:1e-4"), "--core-thickness"),
    (("--constraining-thickness", "x"), "--constraining-thickness"), (("--mass-budget", "-1"), "--mass-budget"),
    (("--min-segment", "0.5"), "--min-segment"), (("--objective", "active"), "--objective"),
])  # fmt: skip
def test_cli_refuses_bad_options_with_exit_2(capsys, args, names):
    _refused(capsys, 2, "treatment", TWO, *args, names=names)


def test_cli_refuses_inputs_found_invalid_after_parsing(capsys, tmp_path):
    _refused(capsys, 1, "treatment", str(ROOT / "problems" / "thesis_table1.toml"), names="[[patch]]")
    _refused(capsys, 1, "treatment", TWO, "--mass-budget", "1e-4", names="--mass-budget")
    (tmp_path / "treatment_old.png").write_bytes(b"")
    _refused(capsys, 1, "treatment", TWO, "--plots", tmp_path, names="--plots")


def test_a_failed_optimisation_exits_3_and_says_so(capsys, monkeypatch):
    def failing(fun_grad, space, x0, maximise, max_iter, extra=None):
        return tr.LocalResult(np.asarray(x0, dtype=float), fun_grad(x0)[0], False, "Iteration limit reached", max_iter)

    monkeypatch.setattr(tr, "_slsqp", failing)
    rc = main(["treatment", TWO, "--vary", "start,length", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 3
    assert "FAILED" in out and err.strip().splitlines()[-1].startswith("acld-opt: error: treatment design failed")
    assert "Iteration limit reached" in err


def test_cli_json_and_plots(capsys, tmp_path):
    out_file, plots = tmp_path / "t.json", tmp_path / "plots"
    rc = main(["treatment", TWO, "--vary", "start,length", "--modes", "1:2,2:1", "--grid", "3", "--quiet",
               "--output", str(out_file), "--plots", str(plots)])  # fmt: skip
    capsys.readouterr()
    assert rc == 0
    import json

    data = json.loads(out_file.read_text())
    assert data["success"] and data["weights"] == pytest.approx([2 / 3, 1 / 3], rel=1e-15)
    eta = np.array(data["cases"]["optimum"]["loss_factors"])
    assert data["objective_optimum"] == pytest.approx(2 / 3 * eta[0] + 1 / 3 * eta[1], rel=1e-12)
    pngs = sorted(p.name for p in plots.glob("*.png"))
    assert "treatment_patch2_start_length.png" in pngs and "treatment_patch1_length_core.png" not in pngs


def test_codesign_gradient_against_the_sensitivity_of_the_constrained_optimum(two):
    """d h2*/d start_2 (central differences of the re-optimised gain) against the first-order sensitivity
    of the optimum written out here, at fixed K* on the perturbed plants: the envelope theorem
    dJ/dtheta where the gain is interior, and J_theta - J_K g_theta / g_K where the patches' strain limit
    g = |eps| at the design load = max_strain holds it (the bundled problem: 2e-4)."""
    from acld_opt.control.objectives import frequency_response, h2_cost

    settings = tr.TreatmentSettings(objective="codesign", vary=("start",))
    space = tr.design_space(two, settings)
    obj = tr.CodesignObjective(build_model(two), space, settings)
    x0 = space.x0.copy()
    _, g = obj.value_and_gradient(x0)
    plant, sol = obj.solve(x0)
    r, K = obj.design.control_weight, sol.K

    def J(p, k):
        return h2_cost(p, k, r)

    def strain(p, k):
        return abs(frequency_response(p, k, p.omega_d)[1])

    h, dk = 1e-4 * two.beam.length, 1e-6 * abs(K[0])
    pp, pm = obj.plant(x0 + h), obj.plant(x0 - h)
    J_t = (J(pp, K) - J(pm, K)) / (2 * h)
    active = plant.strain_limit is not None and abs(strain(plant, K) - plant.strain_limit) <= 1e-6 * plant.strain_limit
    if active:
        J_k = (J(plant, K + dk) - J(plant, K - dk)) / (2 * dk)
        g_t = (strain(pp, K) - strain(pm, K)) / (2 * h)
        g_k = (strain(plant, K + dk) - strain(plant, K - dk)) / (2 * dk)
        J_t = J_t - J_k * g_t / g_k
    assert active == (plant.strain_limit == 2e-4)  # the bundled patches' max_strain binds at the optimum
    # achieved 1.7e-8 (active limit); the inner NLP's tolerance over the step limits it: bar 2e-7
    assert g[0] == pytest.approx(J_t, rel=2e-7), (g, J_t, active)


def test_a_patch_at_the_tip_keeps_its_end_and_its_start_gradient_is_right(two):
    """Patch 2 moved to 70-100 mm (its end on the tip): its one position variable is its start (the length
    follows), its end stays at L, and d eta/d start (= d/d start_2 alone) matches central differences."""
    import dataclasses

    tip = two.replace(patches=(two.patches[0], dataclasses.replace(two.patches[1], start=0.07, end=0.1)))
    settings = tr.TreatmentSettings(vary=("start", "length"))
    space = tr.design_space(tip, settings)
    assert space.variables == ((1, "length"), (2, "start"))
    x = space.x0.copy()
    x[1] = 0.065
    g = space.geometry(x)
    assert g["end_2"] == tip.beam.length and g["start_2"] == 0.065
    assert space.mass(x) == pytest.approx(0.025 * 8000 * 0.875e-3 * (0.03 + 0.035), rel=1e-12)
    obj = tr.PassiveObjective(build_model(tip), space, settings)
    pt = obj.point(x)
    h = 1e-4 * tip.beam.length
    p, m = obj.point(x + [0, h], gradient=False), obj.point(x - [0, h], gradient=False)
    fd = (p.loss_factors[:3] - m.loss_factors[:3]) / (2 * h)
    assert np.max(np.abs(pt.loss_factor_gradient()[:3, 1] - fd)) <= 1e-5 * np.max(np.abs(fd))


# ---------------------------------------------------------------------------------
# Distinct densities: the core's and the constraining layer's (and the two patches') differ, so a
# density taken from the wrong layer shows; the references are a hand sum b L (rho1 h1 + rho2 h2) per
# patch and the exact transfer-matrix solution (acld_opt.physics.exact) of the patched problems
# ---------------------------------------------------------------------------------
DENSITIES = {1: (1200.0, 7600.0), 2: (950.0, 7800.0)}  # patch: (core, constraining layer) [kg/m^3]


@pytest.fixture(scope="module")
def dense():
    import tomllib

    from acld_opt.problem import problem_from_dict

    d = tomllib.loads(Path(TWO).read_text(encoding="utf-8"))
    for k, (core, layer) in DENSITIES.items():
        d["patch"][k - 1]["core"]["density"] = f"{core} kg/m^3"
        d["patch"][k - 1]["constraining_layer"]["density"] = f"{layer} kg/m^3"
    return problem_from_dict(d)


def hand_mass(problem) -> float:
    """b sum_k (end_k - start_k) (rho2_k h2_k + rho1_k h1_k), the densities from DENSITIES."""
    b = problem.beam.width
    return sum(b * (pa.end - pa.start) * (DENSITIES[k][0] * pa.core.thickness + DENSITIES[k][1] * pa.constraining_layer.thickness)
               for k, pa in enumerate(problem.patches, start=1))  # fmt: skip


def test_mass_and_its_gradient_with_distinct_densities_against_a_hand_sum(dense):
    """The treatment's mass, its gradient (written out per variable here: d/d length_k = b areal_k,
    d/d h2_k = b length_k rho2_k, d/d h1_k = b length_k rho1_k, d/d start_k = 0 inside the span) and the
    mass budget's cap on a slice's length axis, at a point off the start, against the hand sum."""
    m0 = hand_mass(dense)
    assert m0 == pytest.approx(0.025 * (0.03 * (1200 * 0.25e-3 + 7600 * 0.625e-3) + 0.03 * (950 * 0.25e-3 + 7800 * 0.625e-3)),
                               rel=1e-14)  # fmt: skip
    space = tr.design_space(dense, tr.TreatmentSettings())  # the budget: the start's mass
    assert space.mass(space.x0) == pytest.approx(m0, rel=1e-14) and space.mass_budget == space.mass(space.x0)  # achieved 0
    x = space.x0.copy()
    for j, (k, q) in enumerate(space.variables):  # every variable moved by a different fraction
        x[j] *= {"start": 0.96, "length": 1.05, "core": 1.3, "constraining": 0.8}[q] + 0.01 * k
    assert space.feasible(x) and hand_mass(space.problem_at(x)) < 0.95 * m0
    p = space.problem_at(x)
    assert space.mass(x) == pytest.approx(hand_mass(p), rel=1e-14)  # achieved 0
    b = dense.beam.width
    want = []
    for k, q in space.variables:
        pa, (rho2, rho1) = p.patches[k - 1], DENSITIES[k]
        length, h2, h1 = pa.end - pa.start, pa.core.thickness, pa.constraining_layer.thickness
        want.append({"start": 0.0, "length": b * (rho2 * h2 + rho1 * h1), "core": b * length * rho2,
                     "constraining": b * length * rho1}[q])  # fmt: skip
    scale = np.abs(want).max()
    assert np.max(np.abs(space.mass_gradient(x) - want)) <= 1e-14 * scale  # achieved 2.2e-18
    # a slice's length axis ends where the budget is spent (patch 1: at 39 mm, the room to patch 2 is 53 mm)
    (sl,) = [s for s in tr.grid_slices(space, lambda y: 0.0, x, 3, True) if s.patch == 1 and s.names[0] == "length"]
    y = x.copy()
    y[sl.axes[0]] = sl.u[-1]
    assert hand_mass(space.problem_at(y)) == pytest.approx(space.mass_budget, rel=1e-13)  # achieved 0


def test_treatment_with_distinct_densities_against_the_hand_sum_and_the_exact_solution(dense):
    """A small passive design (patch lengths and core thicknesses, modes 1 and 2, the budget 1.2 x the
    start's mass): every case's reported mass against the hand sum, the budget spent at the optimum
    (longer patches damp more), and the reported frequencies and loss factors against the exact
    solution of the start and of the optimal problem (and a fresh model of it)."""
    from acld_opt.physics import exact

    m0 = hand_mass(dense)
    settings = tr.TreatmentSettings(vary=("length", "core"), modes=(1, 2), grid=3, mass_budget=1.2 * m0)
    r = tr.design_treatment(dense, settings)
    assert r.success, r.status
    c = r.cases
    assert c["start"]["mass"] == pytest.approx(m0, rel=1e-14)  # achieved 0
    assert c["optimum"]["mass"] == pytest.approx(hand_mass(r.optimal_problem), rel=1e-14)  # achieved 0
    full = 0.025 * 0.1 * (1200 * 0.25e-3 + 7600 * 0.625e-3)  # patch 1's layers over [0, L]
    assert c["full_coverage"]["mass"] == pytest.approx(full, rel=1e-14) and c["bare_beam"]["mass"] == 0
    # SLSQP holds the budget to its feasibility slack (1e-9 of the budget); achieved 4.7e-12
    assert hand_mass(r.optimal_problem) == pytest.approx(1.2 * m0, rel=1e-9)
    for name, problem, bars in (("start", dense, (5e-12, 2e-11)), ("optimum", r.optimal_problem, (5e-10, 2e-9))):
        ref = exact.natural_frequencies(problem, 2)
        df = np.max(np.abs(np.array(c[name]["frequencies_hz"]) / ref.frequencies_hz - 1))
        de = np.max(np.abs(np.array(c[name]["loss_factors"]) / ref.loss_factors - 1))
        print(f"{name}: against exact, frequencies {df:.1e}, loss factors {de:.1e}")
        # start: achieved 7.5e-14, 9.9e-13 (the Ritz model at its converged n); optimum: 2.1e-11, 1.5e-10
        # (the optimiser keeps the start's per-segment degrees at the moved ends: the truncation error there)
        assert df < bars[0] and de < bars[1], (name, df, de)
    fresh = build_model(r.optimal_problem, r.n_modes)
    lam, _ = complex_modes(fresh.matrices["M"], fresh.complex_stiffness(), 2)
    assert np.allclose(c["optimum"]["loss_factors"], lam.imag / lam.real, rtol=2e-9, atol=0)  # achieved 1.8e-10


def test_a_frequency_dependent_patch_core_is_refused_not_taken_at_a_nominal_modulus(tmp_path, capsys):
    """The patch model's modes take one modulus per core: a material core (Deltane 350, whose G* at the
    modes' frequencies differs from any single value) is refused in one line naming the key, rather
    than designed at a nominal modulus (its loss factors were 30-57 % below acld-opt modes')."""
    from acld_opt.cli import main

    text = (ROOT / "problems" / "cantilever_two_patches.toml").read_text(encoding="utf-8")
    i = text.index("[patch.core]")
    j = text.index("[patch.constraining_layer]", i)
    path = tmp_path / "material_patch.toml"
    path.write_text(text[:i] + '[patch.core]\nthickness = "0.25 mm"\nmaterial = "deltane-350"\n\n' + text[j:])
    assert main(["treatment", str(path), "--grid", "3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[[patch]] 1 core material" in err[0]
