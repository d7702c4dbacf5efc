"""Tests of the exact ODE reference solution (acld_opt.exact).

Every test compares against a closed form written out here independently of
the module (classical beam frequency equations, textbook static deflections,
the static Baz tip sensitivity, the sinusoidal exact modes of a pinned-pinned
sandwich), or checks a structural identity (reciprocity, energy balance,
symmetry, limits).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import simpson
from scipy.optimize import brentq

from acld_opt import Problem
from acld_opt.physics import exact
from acld_opt.problem.schema import Beam, ConstrainingLayer, Core, Discretisation, Layer

# --------------------------------------------------------------------------
# problem builders (SI)
# --------------------------------------------------------------------------
T1 = dict(E1=63e9, E3=206.85e9, G2=0.35e6, eta=1.5, h1=0.625e-3, h2=0.25e-3, h3=1.25e-3,
          rho=8000.0, L=0.1, b=0.025)


def treated(*, root="clamped", tip="free", supports="clamped-free", Mt=0.0, Jt=0.0,
            axial_inertia=False, omega_ref=2515.6, **over):
    d = dict(T1, **over)
    return Problem(
        name="table1",
        beam=Beam(length=d["L"], width=d["b"], supports=supports, tip_mass=Mt, tip_rotary_inertia=Jt),
        base=Layer(thickness=d["h3"], youngs_modulus=d["E3"], density=d["rho"]),
        core=Core(thickness=d["h2"], shear_modulus=d["G2"], loss_factor=d["eta"], density=d["rho"],
                  reference_frequency=omega_ref),
        constraining_layer=ConstrainingLayer(thickness=d["h1"], youngs_modulus=d["E1"], density=d["rho"],
                                             root=root, tip=tip),
        discretisation=Discretisation(axial_inertia=axial_inertia),
    )


def bare(*, E=206.85e9, h=1.25e-3, rho=8000.0, L=0.1, b=0.025, supports="clamped-free", Mt=0.0, Jt=0.0):
    return Problem(
        name="bare",
        beam=Beam(length=L, width=b, supports=supports, tip_mass=Mt, tip_rotary_inertia=Jt),
        base=Layer(thickness=h, youngs_modulus=E, density=rho),
    )


def sandwich_constants(d):
    K1, K3 = d["E1"] * d["h1"], d["E3"] * d["h3"]
    D = (d["E1"] * d["h1"] ** 3 + d["E3"] * d["h3"] ** 3) / 12
    h = d["h2"] + d["h1"] / 2 + d["h3"] / 2
    m = d["rho"] * (d["h1"] + d["h2"] + d["h3"])
    return K1, K3, D, h, m


def roots_of(f, lo, hi, n, step=0.01):
    """First n sign-change roots of f on [lo, hi] (brentq), independent of the module."""
    xs = np.arange(lo, hi, step)
    fs = [f(x) for x in xs]
    out = []
    for a, b, fa, fb in zip(xs[:-1], xs[1:], fs[:-1], fs[1:]):
        if fa * fb < 0:
            out.append(brentq(f, a, b, xtol=1e-15, rtol=1e-15))
            if len(out) == n:
                break
    assert len(out) == n
    return np.array(out)


def beta_of(modes, E, h, rho, L):
    """lambda_n L = L (omega^2 rho A / EI)^(1/4) (width cancels)."""
    return L * (modes.eigenvalues.real * rho * h / (E * h**3 / 12)) ** 0.25


# --------------------------------------------------------------------------
# bare beam frequencies
# --------------------------------------------------------------------------
def test_bare_cantilever_frequencies():
    E, h, rho, L = 206.85e9, 1.25e-3, 8000.0, 0.1
    modes = exact.natural_frequencies(bare(), 5)
    beta = beta_of(modes, E, h, rho, L)
    ref = roots_of(lambda x: math.cos(x) + 1.0 / math.cosh(x), 0.5, 16, 5)
    np.testing.assert_allclose(beta, ref, rtol=1e-11)
    np.testing.assert_allclose(beta[:3], [1.875104, 4.694091, 7.854757], atol=1e-6)
    assert np.all(modes.loss_factors == 0)
    # frequency formula omega = (beta/L)^2 sqrt(EI/(rho A))
    om = (ref / L) ** 2 * math.sqrt(E * h**2 / 12 / rho)
    np.testing.assert_allclose(modes.frequencies_hz, om / (2 * math.pi), rtol=1e-10)


def test_bare_pinned_and_clamped_clamped_frequencies():
    E, h, rho, L = 70e9, 2e-3, 2700.0, 0.3
    mp = exact.natural_frequencies(bare(E=E, h=h, rho=rho, L=L, supports="pinned-pinned"), 5)
    np.testing.assert_allclose(beta_of(mp, E, h, rho, L), np.pi * np.arange(1, 6), rtol=1e-11)
    mc = exact.natural_frequencies(bare(E=E, h=h, rho=rho, L=L, supports="clamped-clamped"), 5)
    ref = roots_of(lambda x: math.cos(x) - 1.0 / math.cosh(x), 1.0, 19, 5)
    bc = beta_of(mc, E, h, rho, L)
    np.testing.assert_allclose(bc, ref, rtol=1e-11)
    np.testing.assert_allclose(bc[:3], [4.730041, 7.853205, 10.995608], atol=1e-6)


def tip_mass_equation(beta, mu, j):
    """Classical cantilever with tip mass (ratio mu = Mt/(rho A L)) and rotary
    inertia (j = Jt/(rho A L^3)); w = A (ch - c) + B (sh - s).
    Rows: EI w'' = omega^2 Jt w'  and  EI w''' = -omega^2 Mt w at x = L."""
    ch, sh, c, s = math.cosh(beta), math.sinh(beta), math.cos(beta), math.sin(beta)
    b3j, bmu = beta**3 * j, beta * mu
    a11 = (ch + c) - b3j * (sh + s)
    a12 = (sh + s) - b3j * (ch - c)
    a21 = (sh - s) + bmu * (ch - c)
    a22 = (ch + c) + bmu * (sh - s)
    # divide by cosh^2 to keep it O(1) for large beta
    return (a11 * a22 - a12 * a21) / ch**2


@pytest.mark.parametrize(
    "E,L,h,b,rho,Mt,Jt",
    [
        (210e9, 0.146, 0.381e-3, 0.0127, 7800.0, 6.73e-3, 5.0e-7),  # Plump steel beam
        (70e9, 0.3, 2e-3, 0.02, 2700.0, 0.05, 2e-5),
    ],
)
def test_cantilever_tip_mass_and_inertia(E, L, h, b, rho, Mt, Jt):
    pb = bare(E=E, h=h, rho=rho, L=L, b=b, Mt=Mt, Jt=Jt)
    modes = exact.natural_frequencies(pb, 4)
    rhoA = rho * b * h
    mu, j = Mt / (rhoA * L), Jt / (rhoA * L**3)
    ref = roots_of(lambda x: tip_mass_equation(x, mu, j), 0.05, 14, 4)
    np.testing.assert_allclose(beta_of(modes, E, h, rho, L), ref, rtol=1e-10)
    if Mt == 6.73e-3:
        f1 = modes.frequencies_hz[0]
        print(f"Plump steel beam, tip mass + rotary inertia: f1 = {f1:.4f} Hz")
        assert abs(f1 - 6.09) < 0.01


# --------------------------------------------------------------------------
# statics
# --------------------------------------------------------------------------
def c_closed_form(d):
    K1, K3, D, h, _ = sandwich_constants(d)
    G2, h2, L = d["G2"], d["h2"], d["L"]
    lam2 = G2 / h2 * (1 / K1 + 1 / K3 + h * h / D)
    lam = math.sqrt(lam2)
    return -(G2 * h / (h2 * D * lam2)) * (L**2 / 2 - (1 - 1 / math.cosh(lam * L)) / lam2)


@pytest.mark.parametrize(
    "over",
    [
        {},  # Table 1
        dict(G2=5e6, L=0.25, h2=0.1e-3),  # stiffer core, longer beam (lambda L ~ 16)
        dict(E1=2e9, h1=28e-6, E3=70e9, h3=1e-3, G2=1e6, h2=50e-6, L=0.2, b=0.02),  # PVDF on Al
        dict(G2=2e3),  # very soft core (lambda L << 1)
    ],
)
def test_static_tip_strain_sensitivity(over):
    d = dict(T1, **over)
    c = exact.tip_strain_sensitivity(treated(**over))
    assert c < 0
    assert c == pytest.approx(c_closed_form(d), rel=1e-8)
    if not over:
        assert c == pytest.approx(-0.7095, abs=5e-5)


def test_static_strain_solution_fields():
    """Thesis cantilever: u3' = 0 and u1' = eps at the tip, w'' = 0 at the tip,
    and the eq 27 slip: u3 carries K1 eps / K3 (checked as total axial force 0)."""
    p = treated()
    eps = 1e-4
    r = exact.static_response(p, strain=eps)
    K1, K3, D, h, _ = sandwich_constants(T1)
    assert r.u1_x[-1] == pytest.approx(eps, rel=1e-9)
    assert abs(r.u3_x[-1]) < 1e-12 * eps
    assert abs(r.w_xx[-1]) < 1e-9 * np.max(np.abs(r.w_xx))
    # static, no load: total axial force K1 (u1' - eps) + K3 u3' vanishes everywhere
    N = K1 * (r.u1_x - eps) + K3 * r.u3_x
    assert np.max(np.abs(N)) < 1e-9 * K1 * eps
    # and the shear resultant D w''' - h tau is zero everywhere (no transverse load)
    Q = D * r.w_xxx - h * T1["G2"] * r.gamma
    assert np.max(np.abs(Q)) < 1e-8 * D * np.max(np.abs(r.w_xxx))


def test_bare_static_deflections():
    E, h, b, L = 206.85e9, 1.25e-3, 0.025, 0.1
    EI = E * b * h**3 / 12
    F, p, M = 2.0, 30.0, 0.1
    pc = bare()
    assert exact.static_response(pc, tip_force=F).tip_deflection == pytest.approx(F * L**3 / (3 * EI), rel=1e-11)
    assert exact.static_response(pc, line_load=p).tip_deflection == pytest.approx(p * L**4 / (8 * EI), rel=1e-11)
    rm = exact.static_response(pc, tip_moment=M)
    assert rm.tip_deflection == pytest.approx(M * L**2 / (2 * EI), rel=1e-11)
    assert rm.tip_slope == pytest.approx(M * L / EI, rel=1e-11)
    # whole deflection line under a tip force: F x^2 (3L - x)/(6 EI)
    r = exact.static_response(pc, tip_force=F, x=np.linspace(0, L, 11))
    np.testing.assert_allclose(r.w, F * r.x**2 * (3 * L - r.x) / (6 * EI), rtol=1e-10, atol=1e-18)
    mid = exact.static_response(bare(supports="pinned-pinned"), line_load=p, x=[L / 2]).w[0]
    assert mid == pytest.approx(5 * p * L**4 / (384 * EI), rel=1e-11)
    # pinned-pinned with an end moment at x = L: slopes -ML/(6EI) and ML/(3EI)
    rp = exact.static_response(bare(supports="pinned-pinned"), tip_moment=M, x=[0.0, L])
    assert rp.w_x[0] == pytest.approx(-M * L / (6 * EI), rel=1e-11)
    assert rp.tip_slope == pytest.approx(M * L / (3 * EI), rel=1e-11)
    mid = exact.static_response(bare(supports="clamped-clamped"), line_load=p, x=[L / 2]).w[0]
    assert mid == pytest.approx(p * L**4 / (384 * EI), rel=1e-11)


# --------------------------------------------------------------------------
# treated beam: exact sinusoidal modes of the pinned-pinned sandwich
# --------------------------------------------------------------------------
@pytest.mark.parametrize("eta", [0.0, 0.3, 1.5])
def test_pinned_pinned_sandwich_closed_form(eta):
    """Layers free at both ends, u3(0) = 0: w = sin(k x), u = U cos(k x) + const
    with k = n pi / L solves the problem exactly (no axial inertia), giving
    lambda m = D k^4 + g h^2 k^2 / (1 + g (1/K1 + 1/K3) / k^2), g = G2 (1 + i eta)/h2."""
    p = treated(root="free", tip="free", supports="pinned-pinned", eta=eta)
    modes = exact.natural_frequencies(p, 5)
    K1, K3, D, h, m = sandwich_constants(T1)
    g = T1["G2"] * (1 + 1j * eta) / T1["h2"]
    k = np.arange(1, 6) * np.pi / T1["L"]
    lam = (D * k**4 + g * h * h * k**2 / (1 + g * (1 / K1 + 1 / K3) / k**2)) / m
    np.testing.assert_allclose(modes.eigenvalues, lam, rtol=1e-10)
    np.testing.assert_allclose(modes.loss_factors, lam.imag / lam.real, rtol=1e-8, atol=1e-14)
    if eta == 0.0:
        assert np.all(modes.loss_factors == 0)


def test_loss_flag_and_zero_eta():
    p = treated()
    m_lossless = exact.natural_frequencies(p, 4, loss=False)
    m_eta0 = exact.natural_frequencies(treated(eta=0.0), 4)
    assert np.all(m_lossless.loss_factors == 0) and np.all(m_eta0.loss_factors == 0)
    np.testing.assert_allclose(m_lossless.eigenvalues, m_eta0.eigenvalues, rtol=1e-13)
    m_lossy = exact.natural_frequencies(p, 4)
    assert np.all(m_lossy.loss_factors > 0)
    # lowest modes are found and sorted: a longer request starts with the same values
    np.testing.assert_allclose(exact.natural_frequencies(p, 6).eigenvalues[:4], m_lossy.eigenvalues, rtol=1e-10)


def test_stiff_core_tends_to_composite_beam():
    """G2 -> infinity: no core shear, composite EI = D + h^2 K1 K3/(K1 + K3)."""
    K1, K3, D, h, m = sandwich_constants(T1)
    Dc = D + h * h * K1 * K3 / (K1 + K3)
    beta1 = 1.87510406871196
    f_comp = (beta1 / T1["L"]) ** 2 * math.sqrt(Dc / m) / (2 * math.pi)
    errs = []
    for G2 in (0.35e8, 0.35e9, 0.35e10):  # lambda_s L = 10, 31, 99
        f1 = exact.natural_frequencies(treated(G2=G2), 1, loss=False).frequencies_hz[0]
        errs.append(abs(f1 / f_comp - 1))
    assert errs[2] < 5e-4
    assert errs[1] < 0.15 * errs[0] and errs[2] < 0.15 * errs[1]  # converging (as 1/G2)
    # static tip force, same limit
    F = 1.0
    w = exact.static_response(treated(G2=0.35e10), tip_force=F).tip_deflection
    assert w == pytest.approx(F * T1["L"] ** 3 / (3 * Dc * T1["b"]), rel=1e-3)


@pytest.mark.parametrize("root", ["clamped", "free"])
def test_soft_core_tip_mass_limit(root):
    """G2 -> 0 with the layer tip free: w decouples into an Euler-Bernoulli
    cantilever with EI = b D, rho A = b m and the tip body.  The residual
    coupling is the core energy, relative ~ G2 h^2 0.4 L^2/(h2 D) = 6e-13 in
    lambda for G2 = 1e-6 Pa (1.5e-13 in beta L)."""
    Mt, Jt = 0.02, 2e-5
    p = treated(G2=1e-6, root=root, tip="free", Mt=Mt, Jt=Jt)
    _, _, D, _, m = sandwich_constants(T1)
    L, b = T1["L"], T1["b"]
    ref = roots_of(lambda x: tip_mass_equation(x, Mt / (m * b * L), Jt / (m * b * L**3)), 0.05, 12, 3)
    modes = exact.natural_frequencies(p, 3, loss=False)
    beta = L * (modes.eigenvalues.real * m / D) ** 0.25
    np.testing.assert_allclose(beta, ref, rtol=1e-11)


def test_stiff_core_tip_mass_limit():
    """G2 -> infinity with a tip body: composite cantilever EI = b Dc with
    tip mass and rotary inertia.  Tied tip: the layer force reaches the tip
    body, error O(1/G2).  Free layer tip: the tip moment D w''(L) =
    omega^2 Jt w'(L) must be carried without composite action (N1 = N3 = 0)
    inside a boundary layer of length 1/lambda_s, error O(1/(lambda_s L))."""
    Mt, Jt = 0.02, 2e-5
    K1, K3, D, h, m = sandwich_constants(T1)
    Dc = D + h * h * K1 * K3 / (K1 + K3)
    L, b = T1["L"], T1["b"]
    ref = roots_of(lambda x: tip_mass_equation(x, Mt / (m * b * L), Jt / (m * b * L**3)), 0.05, 12, 2)

    def err(G2, tip):
        modes = exact.natural_frequencies(treated(G2=G2, tip=tip, Mt=Mt, Jt=Jt), 2, loss=False)
        return np.abs(L * (modes.eigenvalues.real * m / Dc) ** 0.25 / ref - 1)

    e_tied = err(0.35e10, "tied")  # lambda_s L = 99
    assert np.all(e_tied < 1e-3)
    e1, e2 = err(0.35e10, "free"), err(0.35e11, "free")
    assert np.all(e1 < 1e-2) and np.all(e2 < 3e-3)
    assert e2[1] < 0.5 * e1[1]  # ~ 1/sqrt(G2)


# --------------------------------------------------------------------------
# harmonic response
# --------------------------------------------------------------------------
@pytest.mark.parametrize("root,tip,Mt,Jt", [("clamped", "free", 0.0, 0.0), ("free", "tied", 0.02, 3e-6)])
def test_harmonic_low_frequency_equals_static(root, tip, Mt, Jt):
    p = treated(root=root, tip=tip, Mt=Mt, Jt=Jt)
    loads = dict(strain=-2e-4, tip_force=0.3, line_load=5.0, tip_moment=0.01)
    s = exact.static_response(p, **loads)
    # Kelvin-Voigt core: G2 (1 + i eta omega/omega_ref) -> G2; inertia ~ omega^2
    # (omega = 1e-6 rad/s: the core loss is 6e-10, the inertia 1e-17 of the stiffness)
    h = exact.harmonic_response(p, 1e-6, core="kelvin-voigt", **loads)
    for name in ("w", "w_x", "u1", "u3", "gamma"):
        a, b = getattr(h, name), getattr(s, name)
        np.testing.assert_allclose(a, b, rtol=1e-8, atol=1e-8 * np.max(np.abs(b)))
        np.testing.assert_allclose(a.real, b, rtol=1e-10, atol=1e-10 * np.max(np.abs(b)))
    assert abs(h.tip_deflection - s.tip_deflection) < 1e-8 * abs(s.tip_deflection)
    # eta = 0 complex core at omega = 0 is exactly the static problem
    h0 = exact.harmonic_response(treated(root=root, tip=tip, Mt=Mt, Jt=Jt, eta=0.0), 0.0, **loads)
    np.testing.assert_allclose(h0.w, s.w, rtol=1e-10, atol=1e-12 * np.max(np.abs(s.w)))


def test_harmonic_resonance_matches_eigenvalue():
    """Forced and eigen solvers agree: near a lossless eigenfrequency the tip
    receptance grows like 1/(omega_n^2 - omega^2)."""
    p = treated(eta=0.0, Mt=0.01)
    wn = exact.natural_frequencies(p, 2).omega[1]
    r = [exact.harmonic_response(p, wn * (1 + d), tip_force=1.0, x=[0.1]).tip_deflection for d in (1e-5, 2e-5)]
    # receptance ~ A/(1 - (omega/wn)^2) near resonance: ratio of the two ~ 2
    assert abs(r[0] / r[1] - 2.0) < 1e-3


# --------------------------------------------------------------------------
# tied tip: reciprocity and energy
# --------------------------------------------------------------------------
@pytest.mark.parametrize("root", ["clamped", "free"])
def test_tied_tip_reciprocity(root):
    """The strain does work b K1 eps (u1(L) - u1(0)); Maxwell-Betti:
    dw(L)/d eps = b K1 d(u1(L) - u1(0))/dF, dw_x(L)/d eps = b K1 d(..)/dM.
    Holds for the complex-symmetric dynamic stiffness as well."""
    p = treated(root=root, tip="tied", Mt=0.02, Jt=3e-6)
    K1 = T1["E1"] * T1["h1"]
    b = T1["b"]
    for omega in (None, 700.0):
        solve = (lambda **kw: exact.static_response(p, **kw)) if omega is None else (
            lambda **kw: exact.harmonic_response(p, omega, **kw))
        re = solve(strain=1.0, x=[0.0, T1["L"]])
        rF = solve(tip_force=1.0, x=[0.0, T1["L"]])
        rM = solve(tip_moment=1.0, x=[0.0, T1["L"]])
        qF = b * K1 * (rF.u1[-1] - rF.u1[0])
        qM = b * K1 * (rM.u1[-1] - rM.u1[0])
        assert abs(re.tip_deflection - qF) < 1e-9 * abs(qF)
        assert abs(re.tip_slope - qM) < 1e-9 * abs(qM)
        # tied: zero core shear at the tip. gamma = (u1 - u3 + h w_x)/h2 is a difference of terms that
        # can be 1e13 times larger than gamma itself (clamped root: gamma is round-off everywhere), so
        # its scale is the terms'; achieved 1e-17 .. 6e-17 of it (static and harmonic, clamped and free root).
        _, _, _, h, _ = sandwich_constants(T1)
        full = solve(strain=1.0)
        terms = np.max(np.abs(full.u1) + np.abs(full.u3) + h * np.abs(full.w_x)) / T1["h2"]
        assert abs(re.gamma[-1]) < 1e-15 * terms


def test_tied_tip_energy():
    """Static: U = F w(L)/2.  Harmonic (complex core): input power equals core
    dissipation, -F Im w(L) = eta G2 b h2 int |gamma|^2 dx."""
    p = treated(root="free", tip="tied", Mt=0.02, Jt=3e-6)
    K1, K3, D, h, _ = sandwich_constants(T1)
    b, G2, h2, eta = T1["b"], T1["G2"], T1["h2"], T1["eta"]
    x = np.linspace(0, T1["L"], 2001)
    F = 1.5
    r = exact.static_response(p, tip_force=F, x=x)
    U = 0.5 * b * simpson(K1 * r.u1_x**2 + K3 * r.u3_x**2 + D * r.w_xx**2 + G2 * h2 * r.gamma**2, x=x)
    assert U == pytest.approx(0.5 * F * r.tip_deflection, rel=1e-8)
    for omega in (300.0, 3000.0):
        rh = exact.harmonic_response(p, omega, tip_force=F, x=x, core="complex")
        diss = eta * G2 * b * h2 * simpson(np.abs(rh.gamma) ** 2, x=x)
        assert -F * rh.tip_deflection.imag == pytest.approx(diss, rel=1e-7)


def test_pinned_pinned_strain_closed_form():
    """Pinned-pinned, layers free: under eps (no reactions by symmetry) the
    static problem reduces to theta'' = ls^2 theta with theta' = eps at both
    ends, so theta = eps sinh(ls xi)/(ls cosh(ls L/2)), xi = x - L/2;
    N1 = (g eps/ls^2)(cosh(ls xi)/cosh(ls L/2) - 1), D w'' = h N1 and
    w(L/2) = (G2 h/(h2 D ls^2)) [L^2/8 - (1 - sech(ls L/2))/ls^2] eps
    (ls = lambda_s of section 2; cf. the cantilever formula with L -> L/2)."""
    eps = 1e-4
    K1, K3, D, h, _ = sandwich_constants(T1)
    G2, h2, L = T1["G2"], T1["h2"], T1["L"]
    ls2 = G2 / h2 * (1 / K1 + 1 / K3 + h * h / D)
    ls = math.sqrt(ls2)
    x = np.linspace(0, L, 41)
    xi = x - L / 2
    r = exact.static_response(treated(root="free", tip="free", supports="pinned-pinned"), strain=eps, x=x)
    theta = eps * np.sinh(ls * xi) / (ls * math.cosh(ls * L / 2))
    np.testing.assert_allclose(r.gamma * h2, theta, rtol=1e-9, atol=1e-12 * np.max(np.abs(theta)))
    w_xx = h * G2 / h2 * eps / (D * ls2) * (np.cosh(ls * xi) / math.cosh(ls * L / 2) - 1)
    np.testing.assert_allclose(r.w_xx, w_xx, rtol=1e-9, atol=1e-12 * np.max(np.abs(w_xx)))
    w_mid = (G2 * h / (h2 * D * ls2)) * (L**2 / 8 - (1 - 1 / math.cosh(ls * L / 2)) / ls2) * eps
    assert w_mid > 0  # compressed layer: sagging curvature, midspan rises
    assert r.w[20] == pytest.approx(w_mid, rel=1e-9)


@pytest.mark.parametrize(
    "supports,root,tip",
    [
        ("clamped-free", "free", "free"),
        ("clamped-free", "clamped", "tied"),
        ("pinned-pinned", "free", "free"),
        ("clamped-clamped", "clamped", "free"),
        ("clamped-clamped", "free", "free"),
        ("clamped-clamped", "free", "tied"),
    ],
)
def test_strain_line_load_reciprocity(supports, root, tip):
    """d(int w dx)/d eps = b K1 d(u1(L) - u1(0))/dp for every support and
    layer end condition (checks the strain rows against the functional);
    static and at omega = 2000 rad/s with the complex core."""
    p = treated(supports=supports, root=root, tip=tip)
    K1, b = T1["E1"] * T1["h1"], T1["b"]
    x = np.linspace(0, T1["L"], 2001)
    for omega in (None, 2000.0):
        solve = (lambda **kw: exact.static_response(p, x=x, **kw)) if omega is None else (
            lambda **kw: exact.harmonic_response(p, omega, x=x, **kw))
        re, rp = solve(strain=1.0), solve(line_load=1.0)
        lhs = simpson(re.w, x=x)
        rhs = b * K1 * (rp.u1[-1] - rp.u1[0])
        assert abs(lhs - rhs) < 1e-8 * abs(rhs)
        if supports != "clamped-clamped":  # tip moment: conjugate w_x(L)
            rM = solve(tip_moment=1.0)
            qM = b * K1 * (rM.u1[-1] - rM.u1[0])
            assert abs(re.tip_slope - qM) < 1e-9 * abs(qM)


def test_clamped_clamped_symmetry():
    """Clamped-clamped with layer clamped at the root and tied at the tip is
    symmetric under x -> L - x (w even, u odd)."""
    p = treated(root="clamped", tip="tied", supports="clamped-clamped")
    r = exact.static_response(p, line_load=10.0)
    np.testing.assert_allclose(r.w, r.w[::-1], rtol=1e-9, atol=1e-10 * np.max(np.abs(r.w)))
    np.testing.assert_allclose(r.u1, -r.u1[::-1], atol=1e-9 * np.max(np.abs(r.u1)))
    np.testing.assert_allclose(r.u3, -r.u3[::-1], atol=1e-9 * np.max(np.abs(r.u3)))
    assert abs(r.u1[-1]) < 1e-12 * np.max(np.abs(r.u1)) + 1e-30


def test_axial_inertia_raises_nothing_and_lowers_frequencies():
    """Axial inertia adds kinetic energy, so (Rayleigh) lowers every frequency slightly."""
    m0 = exact.natural_frequencies(treated(), 3, loss=False)
    m1 = exact.natural_frequencies(treated(axial_inertia=True), 3, loss=False)
    assert np.all(m1.frequencies_hz < m0.frequencies_hz)
    assert np.all(m1.frequencies_hz > 0.97 * m0.frequencies_hz)


# --------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------
def test_unsupported_combinations():
    with pytest.raises(ValueError, match="pinned"):
        exact.natural_frequencies(treated(root="clamped", supports="pinned-pinned"))
    with pytest.raises(ValueError, match="pinned"):
        exact.static_response(treated(root="free", tip="tied", supports="pinned-pinned"))
    with pytest.raises(ValueError, match="tip mass"):
        exact.natural_frequencies(bare(supports="clamped-clamped", Mt=0.1))
    with pytest.raises(ValueError, match="strain"):
        exact.static_response(bare(), strain=1e-4)
    with pytest.raises(ValueError, match="tip force"):
        exact.static_response(bare(supports="pinned-pinned"), tip_force=1.0)
    with pytest.raises(ValueError, match="reference_frequency"):
        exact.harmonic_response(treated(omega_ref=None), 10.0, tip_force=1.0, core="kelvin-voigt")
    with pytest.raises(ValueError, match="both"):
        exact.natural_frequencies(dataclasses.replace(treated(), constraining_layer=None))
    with pytest.raises(ValueError, match="clamped-free"):
        exact.tip_strain_sensitivity(treated(root="free", supports="clamped-clamped"))
