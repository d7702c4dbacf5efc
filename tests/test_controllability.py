"""Controllability per mode against symmetry (an exact, independent reference)."""

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla

from acld_opt import load_problem
from acld_opt.analysis.controllability import controllability, energy_coordinates, gramians
from acld_opt.physics.model import build_model
from acld_opt.physics.statespace import state_space

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
THESIS = load_problem(PROBLEMS / "thesis_table1.toml")


@pytest.fixture(scope="module")
def symmetric():
    """A pinned-pinned sandwich with free layer ends is symmetric about mid-span. (Its basis is cut at
    midspan, the default load and sensor point, symmetrically. n = 8: 35 states; at n = 12, 59, the line
    load's Gramian over the symmetric half spans more than the rank tolerance, 1e-12.)"""
    p = THESIS.replace(**{"beam.supports": "pinned-pinned", "constraining_layer.root": "free"})
    return state_space(build_model(p, 8), ("strain", "tip_force", "line_load"))


@pytest.mark.parametrize("input", ["strain", "line_load"])
def test_symmetric_inputs_cannot_reach_antisymmetric_modes(symmetric, input):
    r = controllability(symmetric, input)
    pbh = r.modes.pbh_controllability
    odd, even = pbh[1::2][:4], pbh[0::2][:4]  # modes 2, 4, ... are antisymmetric
    assert np.all(odd < 1e-10 * even.min())  # achieved 9.2e-12 (strain), 2.3e-13 (line load)
    assert np.array_equal(r.modes.weak()[:4], [1, 3, 5, 7])
    # Gramian rank: exactly the symmetric half of the states.
    assert r.kalman_rank == r.n_states // 2


def test_cantilever_is_controllable_from_each_input_alone():
    """The thesis's ch. 6 claim, asked of the discretised model: full Gramian rank for
    the piezo strain alone and for the tip force alone (Table 1, clamped layer root)."""
    ss = state_space(build_model(THESIS, 8), ("strain", "tip_force"))
    for input in ("strain", "tip_force"):
        r = controllability(ss, input)
        assert r.kalman_rank == r.n_states
        assert r.modes.weak().size == 0


def test_energy_coordinates_measure_energy():
    ss = state_space(build_model(THESIS, 6), ("strain", "tip_force"))
    R = energy_coordinates(ss)
    x = np.random.default_rng(1).standard_normal(ss.n_states)
    e = ss.energies(x)
    assert np.sum((R @ x) ** 2) == pytest.approx(2 * (e["T"] + e["U1"] + e["U2"] + e["U3"])[0], rel=1e-14)  # 5.6e-16


def test_gramian_matches_the_modal_closed_form():
    """Wc = V [g_i conj(g_j) / -(lam_i + conj(lam_j))] V^H with g = V^-1 b: the integral of
    e^{At} b b^T e^{A^T t} done mode by mode, independent of the Lyapunov solver."""
    ss = state_space(build_model(THESIS, 4), ("strain", "tip_force"))
    Wc, _ = gramians(ss, "tip_force")
    R = energy_coordinates(ss)
    A = R @ ss.A @ np.linalg.inv(R)
    lam, V = sla.eig(A)
    g = np.linalg.solve(V, R @ ss.B[:, 1])
    inner = np.outer(g, g.conj()) / -(lam[:, None] + lam.conj()[None, :])
    closed = (V @ inner @ V.conj().T).real
    assert np.abs(Wc - closed).max() < 5e-12 * np.abs(Wc).max()  # achieved 4.3e-13
