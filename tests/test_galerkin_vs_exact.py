"""One problem, many methods: the Ritz-Galerkin model against the exact transfer-matrix
solution (which shares no code with it), on every bundled problem and end condition."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from acld_opt import load_problem
from acld_opt.analysis.modal import modal_analysis
from acld_opt.physics import exact
from acld_opt.physics.model import build_model
from acld_opt.physics.statespace import state_space
from acld_opt.problem.schema import Patch

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
THESIS = load_problem(PROBLEMS / "thesis_table1.toml")
CLD = load_problem(PROBLEMS / "plump_cld_pvf2.toml")

END_CONDITIONS = {
    "cantilever-root-clamped-tip-free": (THESIS, {}),
    "cantilever-root-free-tip-free": (THESIS, {"constraining_layer.root": "free"}),
    "cantilever-root-clamped-tip-tied": (THESIS, {"constraining_layer.tip": "tied"}),
    "cantilever-root-free-tip-tied": (THESIS, {"constraining_layer.root": "free", "constraining_layer.tip": "tied"}),
    "pinned-pinned": (THESIS, {"beam.supports": "pinned-pinned", "constraining_layer.root": "free"}),
    "clamped-clamped-root-clamped": (THESIS, {"beam.supports": "clamped-clamped"}),
    "clamped-clamped-tied": (THESIS, {"beam.supports": "clamped-clamped", "constraining_layer.tip": "tied"}),
    "clamped-clamped-free-free": (THESIS, {"beam.supports": "clamped-clamped", "constraining_layer.root": "free"}),
    "tip-mass-root-clamped-tip-free": (CLD, {"constraining_layer.root": "clamped", "constraining_layer.tip": "free"}),
    "axial-inertia": (THESIS, {"discretisation.axial_inertia": True}),
}


def _patches(supports, *spans):
    """The thesis beam with Table 1 patches over ``spans`` = (start, end, root, tip) [m]."""
    beam = dataclasses.replace(THESIS.beam, supports=supports)
    bare = dataclasses.replace(THESIS, beam=beam, core=None, constraining_layer=None)
    cl = THESIS.constraining_layer
    return dataclasses.replace(bare, patches=tuple(
        Patch(a, b, THESIS.core, dataclasses.replace(cl, root=r, tip=t)) for a, b, r, t in spans))  # fmt: skip


# Partial treatments (issue 11: one interior patch, two patches, a patch clamped at the wall; and the
# other supports): segments with junctions in the exact solution, a piecewise basis in Galerkin.
PATCHES = {
    "patch-interior": _patches("clamped-free", (0.02, 0.07, "free", "free")),
    "patch-clamped-at-wall": _patches("clamped-free", (0.0, 0.04, "clamped", "free")),
    "patch-tied-at-tip": _patches("clamped-free", (0.06, 0.1, "free", "tied")),
    "patches-pinned-pinned": _patches("pinned-pinned", (0.01, 0.04, "free", "free"), (0.06, 0.09, "free", "free")),
    "patches-clamped-clamped": _patches("clamped-clamped", (0.0, 0.03, "clamped", "free"), (0.07, 0.1, "free", "tied")),
}
# A tip body on a patch beam (issue 23): Mt and a rotary inertia Jt large enough that the Jt term of the
# kinetic energy moves every one of the first five modes far beyond the bar (checked below); the last
# segment treated, its layer tied to the body, or bare (the exact solution's two kinds of end rows).
TIP_MT, TIP_JT = 0.02, 3e-6  # [kg], [kg m^2] (the patched beam itself: 0.037 kg)
TIP_BODY = {"patches-tip-body": ((0.0, 0.04, "clamped", "free"), (0.06, 0.1, "free", "tied")),
            "patches-tip-body-bare-tip": ((0.0, 0.04, "clamped", "free"), (0.05, 0.08, "free", "free"))}
for _name, _spans in TIP_BODY.items():
    _tip = _patches("clamped-free", *_spans)
    PATCHES[_name] = dataclasses.replace(_tip, beam=dataclasses.replace(_tip.beam, tip_mass=TIP_MT,
                                                                        tip_rotary_inertia=TIP_JT))  # fmt: skip
# Core and constraining layer of distinct densities (every other patch case has 8000 kg/m^3 in both,
# where swapped densities cannot show): a polymer core under a piezoceramic layer.
_dense = _patches("clamped-free", (0.0, 0.04, "clamped", "free"), (0.06, 0.1, "free", "free"))
PATCHES["patches-distinct-densities"] = dataclasses.replace(_dense, patches=tuple(
    dataclasses.replace(pa, core=dataclasses.replace(pa.core, density=1200.0),
                        constraining_layer=dataclasses.replace(pa.constraining_layer, density=7600.0))
    for pa in _dense.patches))  # fmt: skip
CASES = {p.stem: load_problem(p) for p in sorted(PROBLEMS.glob("*.toml"))}
CASES.update({name: base.replace(**change) for name, (base, change) in END_CONDITIONS.items()})
CASES.update(PATCHES)


#: Per case, (frequencies, loss factors): max relative error of the first five modes at the default
#: n_modes, as achieved (printed with pytest -s), and the bar, about 10x that. The errors are the
#: Ritz truncation's (1e-12 .. 1e-8), above round-off (<= 1.2e-13 here), so the bars do not depend on the BLAS.
#: Bare beams have zero loss factors in both solutions (checked absolutely, 1e-12).
ACHIEVED = {
    "plump_aluminium": (2.4e-10, 0.0),
    "plump_cld_pvf2": (3.9e-10, 1.3e-9),
    "plump_cld_steel": (2.5e-10, 2.2e-8),
    "plump_steel": (2.4e-10, 0.0),
    "thesis_table1": (5.3e-9, 2.0e-10),
    "cantilever-root-clamped-tip-free": (5.3e-9, 2.0e-10),
    "cantilever-root-free-tip-free": (3.1e-9, 8.6e-9),
    "cantilever-root-clamped-tip-tied": (6.6e-9, 4.4e-8),
    "cantilever-root-free-tip-tied": (5.7e-9, 6.1e-8),
    "pinned-pinned": (4.4e-10, 2.0e-9),  # basis cut at the midspan load and sensor
    "clamped-clamped-root-clamped": (3.8e-11, 1.7e-10),  # cut at midspan
    "clamped-clamped-tied": (5.2e-12, 3.8e-11),  # cut at midspan
    "clamped-clamped-free-free": (2.0e-11, 8.9e-11),  # cut at midspan
    "tip-mass-root-clamped-tip-free": (3.9e-10, 2.8e-9),
    "axial-inertia": (5.3e-9, 3.1e-9),
    "cantilever_two_patches": (7.3e-11, 8.2e-10),
    "patch-interior": (1.1e-10, 1.9e-9),
    "patch-clamped-at-wall": (1.3e-9, 9.2e-9),
    "patch-tied-at-tip": (1.4e-9, 1.3e-8),
    "patches-pinned-pinned": (1.1e-12, 1.5e-11),
    "patches-clamped-clamped": (7.5e-11, 1.8e-9),
    "patches-tip-body": (1.6e-12, 6.4e-12),  # at the default n_modes 12 (n = 10: 5.2e-9, 3.2e-8; 16: 7e-16, 1.2e-13)
    "patches-tip-body-bare-tip": (1.8e-12, 4.1e-11),  # n = 12 (10: 9.8e-9, 2.1e-7; 16: 3.9e-13, 1.7e-12)
    "patches-distinct-densities": (4.3e-10, 3.0e-9),  # the densities swapped move the frequencies 8.6 %
}


def test_every_case_has_a_bar():
    assert set(ACHIEVED) == set(CASES)


@pytest.mark.parametrize("name", CASES)
def test_first_five_modes_match_exact_at_default_n_modes(name):
    problem = CASES[name]
    galerkin = modal_analysis(build_model(problem), 5)
    ref = exact.natural_frequencies(problem, 5)
    f_err = np.max(np.abs(galerkin.frequencies_hz / ref.frequencies_hz - 1))
    f_bar = 10 * ACHIEVED[name][0]
    print(f"{name}: frequencies {f_err:.1e} (bar {f_bar:.0e})", end="; ")
    assert f_err < f_bar
    if np.all(ref.loss_factors == 0):
        assert np.max(np.abs(galerkin.loss_factors)) < 1e-12
        return
    eta_err = np.max(np.abs(np.asarray(galerkin.loss_factors) / ref.loss_factors - 1))
    eta_bar = 10 * ACHIEVED[name][1]
    print(f"loss factors {eta_err:.1e} (bar {eta_bar:.0e})")
    assert eta_err < eta_bar


@pytest.mark.parametrize("name", TIP_BODY)
def test_the_tip_body_case_sees_the_rotary_inertia(name):
    """The patch beams with a tip body test the Jt term only if Jt matters there: the Galerkin modes without
    it (Jt = 0 in the same model) are off the exact ones by far more than the bar of the mode test.
    Measured without Jt: frequencies 1.1 % .. 60 % off (tied: mode 2 at 423.7 Hz against 348.2 Hz), loss
    factors 0.6 % .. 85 %; the least-moved mode by 1.2 % and 1.0 % with the bare tip segment."""
    problem = CASES[name]
    m = build_model(problem)
    assert m.params["Jt"] == TIP_JT and m.params["Mt"] == TIP_MT
    with_jt, without = modal_analysis(m, 5), modal_analysis(m.with_parameters(Jt=0.0), 5)
    ref = exact.natural_frequencies(problem, 5)
    f_bar, eta_bar = (10 * a for a in ACHIEVED[name])
    assert np.max(np.abs(with_jt.frequencies_hz / ref.frequencies_hz - 1)) < f_bar
    f_off = np.abs(without.frequencies_hz / ref.frequencies_hz - 1)
    eta_off = np.abs(np.asarray(without.loss_factors) / ref.loss_factors - 1)
    print(f"Jt dropped: frequencies off by {f_off.round(4)}, loss factors by {eta_off.round(4)}")
    assert np.all(f_off > 1e6 * f_bar) and np.all(eta_off > 1e6 * eta_bar)  # every mode moves


@pytest.mark.parametrize("name", ["thesis_table1", "cantilever-root-free-tip-tied", "pinned-pinned",
                                  "clamped-clamped-root-clamped", "plump_cld_steel"])  # fmt: skip
def test_static_and_harmonic_fields_match_exact(name):
    problem = CASES[name]
    m = build_model(problem)
    L = problem.beam.length
    x = np.linspace(0, L, 9)
    loads = {"strain": 1e-4, "line_load": 3.0}
    B = m.input_matrix(tuple(loads)) @ np.array(list(loads.values()))
    for omega in (0.0, 0.7 * modal_analysis(m, 1).angular_frequencies[0]):
        K = m.complex_stiffness() - omega**2 * m.matrices["M"]
        q = np.linalg.solve(K, B)
        ref = exact.harmonic_response(problem, omega, core="complex", x=x, **loads)
        for field, galerkin in (("w", m.field_rows("w", x) @ q), ("u1", m.field_rows("u1", x) @ q),
                                ("u3", m.field_rows("u3", x) @ q)):  # fmt: skip
            expected = getattr(ref, field)
            scale = np.abs(expected).max()
            # The Ritz basis reproduces these fields to round-off (achieved <= 2.5e-14 of the
            # largest value, worst u3 pinned-pinned): bar 1e-12, 40x.
            assert np.abs(galerkin - expected).max() < 1e-12 * scale, (field, omega)


def test_one_problem_many_methods_static_sensitivity():
    """c = dw(L)/d eps of Table 1 in SI by four routes: closed form (physics notes),
    exact ODE solution, Galerkin statics, and the DC gain of the Kelvin-Voigt state space."""
    from tests.test_model import static_c_closed_form

    m = build_model(THESIS)
    closed = static_c_closed_form(THESIS)
    ode = exact.tip_strain_sensitivity(THESIS)
    galerkin = (m.field_rows("w", THESIS.beam.length) @ np.linalg.solve(m.stiffness, m.input_matrix(("strain",))))[0, 0]
    ss = state_space(m, ("strain",))
    C, D, _ = ss.output("tip_displacement")
    dc = float(C @ np.linalg.solve(-ss.A, ss.B[:, 0]) + D[0])
    assert [ode, galerkin, dc] == pytest.approx([closed] * 3, rel=2e-14)  # achieved <= 1.8e-15 (round-off)
    assert closed == pytest.approx(-0.7095, abs=5e-5)


def test_one_problem_many_methods_harmonic_tip_amplitude():
    """Uncontrolled tip response at 100 rad/s with the Kelvin-Voigt core: exact ODE
    solution against the state-space frequency response."""
    p = THESIS
    omega, F = p.excitation.frequency, p.excitation.amplitude
    ref = exact.harmonic_response(p, omega, tip_force=F, core="kelvin-voigt", x=[p.beam.length])
    ss = state_space(build_model(p), ("tip_force",))
    C, D, _ = ss.output("tip_displacement")
    g = C @ np.linalg.solve(1j * omega * np.eye(ss.n_states) - ss.A, ss.B[:, 0]) + D[0]
    assert complex(g * F) == pytest.approx(complex(ref.tip_deflection), rel=1e-13)  # achieved 1.1e-15
    assert abs(ref.tip_deflection) == pytest.approx(0.0050, rel=2e-3)
