"""Loads, sensors and loops on every support (issue "every command right or refusing").

* A point force at an interior station (``[excitation] position``; default the
  tip on a clamped-free beam, midspan otherwise) in the exact reference (a jump
  in shear) and the Galerkin model (``point_force``), checked against textbook
  static deflections of a bare Euler-Bernoulli beam.
* The measured output at ``[beam] sensor_position`` (``sensor_displacement``,
  ``sensor_velocity``) that the stability loop uses; on a clamped-free beam it is
  the tip output, bit for bit.
* Galerkin against the exact reference on treated pinned-pinned and
  clamped-clamped beams at the new load and sensor positions.
* Refusals: a loop without authority (bare beam: no strain) or with an
  identically zero signal (w(L) where x = L is a support); a marginally stable
  (undamped) open loop, which used to be reported UNSTABLE with noise gains.
* The convergence flag of a critical gain above the highest converged mode.
* A property test over random valid problems on all three supports.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from acld_opt.analysis.modal import modal_analysis
from acld_opt.analysis.stability import (
    FeedbackLaw,
    classify_eigenvalues,
    critical_gains,
    feedback_loop,
)
from acld_opt.physics import exact
from acld_opt.physics.model import build_model
from acld_opt.physics.statespace import state_space
from acld_opt.problem.reader import load_problem, problem_from_dict
from acld_opt.problem.schema import (
    Beam,
    ConstrainingLayer,
    Core,
    Excitation,
    Layer,
    Problem,
    ProblemError,
    load_position,
    sensor_position,
)

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
THESIS = load_problem(PROBLEMS / "thesis_table1.toml")
PP = {"beam.supports": "pinned-pinned", "constraining_layer.root": "free"}
CC = {"beam.supports": "clamped-clamped"}

# bare aluminium strip
L, B, H, E, RHO = 0.3, 0.02, 2e-3, 70e9, 2700.0
EI = E * B * H**3 / 12


def bare(supports: str, **beam) -> Problem:
    return Problem("bare", Beam(L, B, supports, **beam), Layer(H, E, RHO))


# ---------------------------------------------------------------------------
# closed forms: static point loads on a bare Euler-Bernoulli beam
# ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "supports, closed",
    [("pinned-pinned", lambda P: P * L**3 / (48 * EI)), ("clamped-clamped", lambda P: P * L**3 / (192 * EI))],
)
def test_exact_midspan_point_load_closed_form(supports, closed):
    P = 3.0
    r = exact.static_response(bare(supports), point_force=P, x=[L / 2, L / 2 * (1 - 1e-9), L / 2 * (1 + 1e-9)])
    assert r.w[0] == pytest.approx(closed(P), rel=1e-12)  # achieved ~2e-15
    # the shear resultant D b w''' jumps by P across the load (and w''' is antisymmetric about it)
    assert EI * (r.w_xxx[2] - r.w_xxx[1]) == pytest.approx(P, rel=1e-6)
    assert EI * r.w_xxx[2] == pytest.approx(P / 2, rel=1e-6)


def test_exact_off_centre_point_loads_closed_form():
    P, a = 2.0, 0.37 * L
    pp = exact.static_response(bare("pinned-pinned"), point_force=P, position=a, x=[a])
    assert pp.w[0] == pytest.approx(P * a**2 * (L - a) ** 2 / (3 * EI * L), rel=1e-12)
    cc = exact.static_response(bare("clamped-clamped"), point_force=P, position=a, x=[a])
    assert cc.w[0] == pytest.approx(P * a**3 * (L - a) ** 3 / (3 * EI * L**3), rel=1e-12)
    cf = exact.static_response(bare("clamped-free"), point_force=P, position=a, x=[a, L])
    assert cf.w[0] == pytest.approx(P * a**3 / (3 * EI), rel=1e-12)
    assert cf.w[1] == pytest.approx(P * a**2 * (3 * L - a) / (6 * EI), rel=1e-12)


def test_exact_point_load_profile_and_reciprocity():
    """The whole deflection line of an off-centre load on a pinned-pinned strip, and Maxwell's
    reciprocity w(x1; P at x2) = w(x2; P at x1) on a treated clamped-clamped beam (the jump in
    shear through the core coupling)."""
    P, a = 2.0, 0.37 * L
    x = np.linspace(0, L, 401)
    r = exact.static_response(bare("pinned-pinned"), point_force=P, position=a, x=x)
    bb = L - a
    closed = np.where(x <= a, P * bb * x * (L**2 - bb**2 - x**2), P * a * (L - x) * (L**2 - a**2 - (L - x) ** 2))
    assert np.abs(r.w - closed / (6 * EI * L)).max() < 1e-12 * np.abs(r.w).max()
    p = THESIS.replace(**CC, **{"constraining_layer.tip": "tied"})
    x1, x2 = 0.023, 0.071
    w12 = exact.static_response(p, point_force=1.0, position=x2, x=[x1]).w[0]
    w21 = exact.static_response(p, point_force=1.0, position=x1, x=[x2]).w[0]
    assert w12 == pytest.approx(w21, rel=1e-10)
    h12 = exact.harmonic_response(p, 2000.0, point_force=1.0, position=x2, core="complex", x=[x1]).w[0]
    h21 = exact.harmonic_response(p, 2000.0, point_force=1.0, position=x1, core="complex", x=[x2]).w[0]
    assert complex(h12) == pytest.approx(complex(h21), rel=1e-10)


def test_point_force_at_the_tip_is_the_tip_force():
    p = bare("clamped-free")
    x = np.linspace(0, L, 7)
    a = exact.static_response(p, point_force=1.0, x=x)
    b = exact.static_response(p, tip_force=1.0, x=x)
    assert np.allclose(a.w, b.w, rtol=1e-13, atol=0)
    h = exact.harmonic_response(THESIS, 100.0, point_force=1.0, core="kelvin-voigt", x=[0.1])
    t = exact.harmonic_response(THESIS, 100.0, tip_force=1.0, core="kelvin-voigt", x=[0.1])
    assert complex(h.w[0]) == pytest.approx(complex(t.w[0]), rel=1e-12)
    # Galerkin: the same column, bit for bit, and the same outputs
    m = build_model(THESIS)
    Bq = m.input_matrix(("tip_force", "point_force"))
    assert np.array_equal(Bq[:, 0], Bq[:, 1])
    ss = state_space(m, ("strain",))
    for sensor, tip in (("sensor_displacement", "tip_displacement"), ("sensor_velocity", "tip_velocity")):
        assert np.array_equal(ss.output(sensor)[0], ss.output(tip)[0])


@pytest.mark.parametrize(
    "supports, closed", [("pinned-pinned", L**3 / (48 * EI)), ("clamped-clamped", L**3 / (192 * EI))]
)
def test_galerkin_midspan_point_load_converges_to_closed_form(supports, closed):
    """The basis is cut at the load (docs/model.md, "Point loads and sensors"), so the kink of w''
    under it is resolved: the cubic static deflection line to round-off at the converged n and at
    n = 40 (with one polynomial over the span it converged only algebraically, 2e-4 at the converged n)."""
    p = bare(supports)
    for n in (None, 40):
        m = build_model(p, n)
        q = np.linalg.solve(m.stiffness, m.input_matrix(("point_force",))[:, 0])
        assert abs((m.field_rows("w", L / 2) @ q)[0] / closed - 1) < 1e-12  # achieved <= 6.9e-15


# ---------------------------------------------------------------------------
# problem keys
# ---------------------------------------------------------------------------
def _toml_dict(supports, excitation=None, beam_extra=None):
    d = {
        "problem": {"name": "t"},
        "beam": {"length": "300 mm", "width": "20 mm", "supports": supports, **(beam_extra or {})},
        "base": {"thickness": "2 mm", "youngs_modulus": "70 GPa", "density": "2700 kg/m^3"},
    }
    if excitation is not None:
        d["excitation"] = {"amplitude": "1 N", "frequency": "100 rad/s", **excitation}
    return d


def test_default_positions_tip_or_midspan():
    for supports, x in (("clamped-free", L), ("pinned-pinned", L / 2), ("clamped-clamped", L / 2)):
        p = problem_from_dict(_toml_dict(supports, {"kind": "tip-force"}))
        assert load_position(p) == pytest.approx(x) and sensor_position(p) == pytest.approx(x)
        assert build_model(p, 6).sensor_position == pytest.approx(x)


def test_position_keys_are_read_with_units():
    p = problem_from_dict(_toml_dict("pinned-pinned", {"kind": "point-force", "position": "90 mm"},
                                     {"sensor_position": "0.2 m"}))  # fmt: skip
    assert p.excitation.position == pytest.approx(0.09) and p.beam.sensor_position == pytest.approx(0.2)
    assert load_position(p) == pytest.approx(0.09) and sensor_position(p) == pytest.approx(0.2)


@pytest.mark.parametrize(
    "supports, excitation, beam_extra, match",
    [
        ("pinned-pinned", {"kind": "point-force", "position": "300 mm"}, None, r"\[excitation\] position: x = L is a support"),
        ("clamped-clamped", None, {"sensor_position": "300 mm"}, r"\[beam\] sensor_position: x = L is a support"),
        ("clamped-free", {"kind": "point-force", "position": "0 m"}, None, r"\[excitation\] position: must lie in \(0, L\]"),
        ("clamped-free", None, {"sensor_position": "0.5 m"}, r"\[beam\] sensor_position: must lie in"),
        ("pinned-pinned", {"kind": "distributed", "amplitude": "1 N/m", "position": "0.1 m"}, None, "no position"),
    ],
)
def test_positions_off_the_beam_or_on_a_support_are_refused(supports, excitation, beam_extra, match):
    with pytest.raises(ProblemError, match=match):
        problem_from_dict(_toml_dict(supports, excitation, beam_extra))


def test_replace_validates_positions():
    with pytest.raises(ProblemError, match="support"):
        THESIS.replace(**PP, **{"beam.sensor_position": 0.1})
    p = THESIS.replace(**PP, **{"beam.sensor_position": 0.04})
    assert sensor_position(p) == 0.04


# ---------------------------------------------------------------------------
# Galerkin vs exact on treated pinned-pinned and clamped-clamped beams
# ---------------------------------------------------------------------------
CASES = {
    "pinned-pinned": THESIS.replace(**PP),
    "clamped-clamped": THESIS.replace(**CC),
    "clamped-clamped-layer-free": THESIS.replace(**CC, **{"constraining_layer.root": "free"}),
}


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request):
    p = CASES[request.param]
    m = build_model(p)
    return p, m, state_space(m, ("strain", "point_force"))


def test_galerkin_matches_exact_modes(case):
    p, m, _ = case
    ref = exact.natural_frequencies(p, 5)
    got = modal_analysis(m, 5)
    assert got.frequencies_hz == pytest.approx(ref.frequencies_hz, rel=1e-6)  # achieved <= 6e-9
    assert got.loss_factors == pytest.approx(ref.loss_factors, rel=1e-6)  # achieved <= 1e-8


@pytest.mark.parametrize("omega", [0.0, 100.0, 3000.0])
def test_galerkin_matches_exact_at_the_sensor(case, omega):
    """Kelvin-Voigt harmonic response at the sensor (midspan): strain -> w(x_s) is
    spectrally accurate; point force -> w(x_s) (collocated at midspan) converges
    algebraically (the kink under the load) and is checked to 1e-3."""
    p, m, ss = case
    xs = m.sensor_position
    assert xs == pytest.approx(p.beam.length / 2)
    C, D, _ = ss.output("sensor_displacement")
    X = np.linalg.solve(1j * omega * np.eye(ss.n_states) - ss.A, ss.B)
    g = C @ X + D
    strain = exact.harmonic_response(p, omega, strain=1.0, core="kelvin-voigt", x=[xs]).w[0]
    force = exact.harmonic_response(p, omega, point_force=1.0, core="kelvin-voigt", x=[xs]).w[0]
    assert complex(g[0]) == pytest.approx(complex(strain), rel=1e-9)  # achieved ~1e-14
    assert complex(g[1]) == pytest.approx(complex(force), rel=1e-3)  # achieved ~4e-4


def test_galerkin_matches_exact_load_and_sensor_apart():
    p = THESIS.replace(**PP, **{"beam.sensor_position": 0.03, "excitation.kind": "point-force",
                                "excitation.position": 0.07})  # fmt: skip
    m = build_model(p)
    ss = state_space(m, ("strain", "point_force"))
    C, D, _ = ss.output("sensor_displacement")
    for omega in (0.0, 100.0):
        g = C @ np.linalg.solve(1j * omega * np.eye(ss.n_states) - ss.A, ss.B) + D
        ref = [exact.harmonic_response(p, omega, core="kelvin-voigt", x=[0.03], **kw).w[0]
               for kw in ({"strain": 1.0}, {"point_force": 1.0})]  # fmt: skip
        assert complex(g[0]) == pytest.approx(complex(ref[0]), rel=1e-9)
        assert complex(g[1]) == pytest.approx(complex(ref[1]), rel=1e-4)  # achieved ~1e-5


def test_point_force_work_in_the_energies():
    p = CASES["pinned-pinned"]
    m = build_model(p, 8)
    ss = state_space(m, ("point_force",))
    x = np.random.default_rng(0).standard_normal(ss.n_states)
    e = ss.energies(x, u=[2.5])
    q = ss.Px @ x
    assert e["W1"][0] == pytest.approx(2.5 * (m.field_rows("w", m.load_position) @ q)[0], rel=1e-12)


# ---------------------------------------------------------------------------
# refusals and regressions
# ---------------------------------------------------------------------------
def test_bare_beam_loop_is_refused():
    ss = state_space(build_model(load_problem(PROBLEMS / "plump_steel.toml")), ("strain", "tip_force"))
    assert ss.input_is_zero("strain")
    with pytest.raises(ProblemError, match=r"\[core\]: no treatment, the strain input has no authority"):
        feedback_loop(ss, "displacement")


def test_zero_signals_where_the_tip_is_a_support():
    m = build_model(CASES["pinned-pinned"], 8)
    s = state_space(m, ("strain", "tip_force", "tip_moment", "point_force"))
    assert s.input_is_zero("tip_force") and not s.input_is_zero("tip_moment")
    assert not s.input_is_zero("point_force") and not s.input_is_zero("strain")
    assert s.output_is_zero("tip_displacement") and s.output_is_zero("tip_velocity")
    assert not s.output_is_zero("tip_slope") and not s.output_is_zero("sensor_displacement")
    with pytest.raises(ProblemError, match="output 'tip_displacement': identically zero"):
        s.require_signal("strain", "tip_displacement")
    with pytest.raises(ProblemError, match="input 'tip_force': identically zero.*point_force"):
        s.require_signal("tip_force", "sensor_displacement")
    cc = state_space(build_model(CASES["clamped-clamped"], 8), ("strain", "tip_moment"))
    assert cc.input_is_zero("tip_moment")
    # and where x = L is free, nothing is zero
    cf = state_space(build_model(THESIS, 8), ("strain", "tip_force", "tip_moment"))
    assert not any(cf.input_is_zero(n) for n in ("strain", "tip_force", "tip_moment"))
    assert not cf.output_is_zero("tip_displacement")


def test_stability_on_pinned_pinned_uses_the_midspan_sensor():
    """Used to report 'stable up to K = 50' about w(L) = 0. Now the loop is on w(L/2)
    and its first critical gain puts a closed-loop eigenvalue on the axis."""
    ss = state_space(build_model(CASES["pinned-pinned"]), ("strain", "point_force"))
    loop = feedback_loop(ss, "displacement")
    assert np.array_equal(loop.C, ss.output("sensor_displacement")[0])
    res = critical_gains(loop, 50.0)
    assert res.open_loop == "stable" and res.converged is True
    assert res.sensor_position == pytest.approx(0.05)
    first = next(c for c in res.critical_gains if c.destabilising)
    assert first.gain == res.stable_up_to < 50.0
    lam = loop.eigenvalues(first.gain)
    assert np.min(np.abs(lam - 1j * first.frequency_rad_s)) < 1e-6 * first.frequency_rad_s
    assert np.max(loop.eigenvalues(0.99 * first.gain).real) < 0 < np.max(loop.eigenvalues(1.01 * first.gain).real)


def test_undamped_open_loop_is_marginal_not_unstable():
    """A bare beam's state space has eigenvalues with real parts +-1e-14 |lambda| (round-off):
    the old test max(Re) < 0 called it UNSTABLE. An undamped treated beam is refused by the
    crossing analysis (Im G is noise on the axis; it reported gains of 3e-10)."""
    bare_ss = state_space(build_model(load_problem(PROBLEMS / "plump_steel.toml")), ("tip_force",))
    assert classify_eigenvalues(np.linalg.eigvals(bare_ss.A)) == "marginally stable"
    undamped = THESIS.replace(**{"core.loss_factor": 0.0})
    loop = feedback_loop(state_space(build_model(undamped), ("strain", "tip_force")), "displacement")
    with pytest.raises(ProblemError, match="marginally stable"):
        critical_gains(loop, 50.0)
    assert classify_eigenvalues(np.array([-1.0 + 10j, -1.0 - 10j])) == "stable"
    assert classify_eigenvalues(np.array([1e-3 + 10j, 1e-3 - 10j])) == "unstable"


def test_thesis_stability_numbers_unchanged_and_converged():
    ss = state_space(build_model(THESIS), ("strain", "tip_force"))
    res = critical_gains(feedback_loop(ss, FeedbackLaw("displacement", "printed")), 50.0)
    assert res.open_loop_stable and res.open_loop == "stable" and res.converged is True
    assert res.stable_up_to == pytest.approx(0.22873088385407772, rel=1e-9)
    d = res.to_dict()
    assert d["converged"] is True and d["convergence"] == "" and d["sensor_position_m"] == pytest.approx(0.1)


def test_critical_gain_above_the_converged_modes_is_flagged():
    ss = state_space(build_model(THESIS, 6), ("strain", "tip_force"))
    res = critical_gains(feedback_loop(ss, FeedbackLaw("pd", "printed")), 50.0)
    assert res.converged is False
    assert "not converged in n" in res.convergence and "n_modes = 6" in res.convergence
    tiny = state_space(build_model(THESIS, 2), ("strain", "tip_force"))
    res = critical_gains(feedback_loop(tiny, FeedbackLaw("displacement", "printed")), 50.0)
    assert res.converged is None and "too few" in res.convergence


def test_exact_refuses_a_point_force_on_a_support():
    with pytest.raises(ValueError, match="position"):
        exact.static_response(bare("pinned-pinned"), point_force=1.0, position=L)
    with pytest.raises(ValueError, match="point_force"):
        exact.static_response(bare("clamped-clamped"), tip_force=1.0)


# ---------------------------------------------------------------------------
# property test: random valid problems on all three supports
# ---------------------------------------------------------------------------
@st.composite
def problems(draw, supports):
    length = draw(st.floats(0.1, 0.5))
    beam = Beam(length, 0.025, supports)
    base = Layer(draw(st.floats(0.5e-3, 3e-3)), draw(st.floats(50e9, 210e9)), draw(st.floats(2000, 8000)))
    if not draw(st.sampled_from((True, True, False))):  # treated two times in three
        return Problem("random-bare", beam, base)
    if supports == "pinned-pinned":
        root, tip = "free", "free"
    else:
        root, tip = draw(st.sampled_from(("clamped", "free"))), draw(st.sampled_from(("free", "tied")))
    core = Core(draw(st.floats(0.05e-3, 0.5e-3)), draw(st.floats(0.1e6, 10e6)),
                draw(st.one_of(st.just(0.0), st.floats(1e-3, 1.5))),  # no subnormal loss factors
                draw(st.floats(500, 8000)))  # fmt: skip
    layer = ConstrainingLayer(draw(st.floats(0.1e-3, 1e-3)), draw(st.floats(10e9, 100e9)), draw(st.floats(1500, 8000)),
                              root=root, tip=tip)  # fmt: skip
    return Problem("random", beam, base, core, layer, excitation=Excitation("point-force"))


@pytest.mark.parametrize("supports", ["clamped-free", "pinned-pinned", "clamped-clamped"])
@settings(max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_random_problems_on_every_support(supports, data):
    p = data.draw(problems(supports))
    m = build_model(p)
    for name in ("M", "K_ext", "K_bend", "K_shear"):
        A = m.matrices[name]
        scale = max(np.abs(A).max(), 1e-300)
        assert np.allclose(A, A.T, rtol=0, atol=1e-12 * scale), name
        assert np.linalg.eigvalsh(0.5 * (A + A.T)).min() >= -1e-9 * scale, name
    got = modal_analysis(m, 3)
    assert np.all(got.frequencies_hz > 0) and np.all(np.diff(got.frequencies_hz) > 0)
    ref = exact.natural_frequencies(p, 3)
    assert got.frequencies_hz == pytest.approx(ref.frequencies_hz, rel=1e-6)
    # the load and the sensor sit where they mean something: neither column nor row is zero
    ss = state_space(m.with_parameters(omega_ref=1e4), ("point_force",))  # any omega_ref: only B and C matter
    assert not ss.input_is_zero("point_force") and not ss.output_is_zero("sensor_displacement")
    assert math.isclose(m.load_position, p.beam.length if p.beam.supports == "clamped-free" else p.beam.length / 2)
