"""Modal analysis of the Ritz model: frequencies, mode shapes, modal loss factors.

The axial coordinates carry no inertia in the Baz model, so they are
condensed out exactly (they obey statics at every frequency); with the
core's complex modulus G2 (1 + i eta) the condensed stiffness is complex and
frequency independent, and the eigenvalues lambda_n = omega_n^2 (1 + i eta_n)
give the modal loss factor eta_n = Im(lambda_n) / Re(lambda_n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .model import BeamModel
from .problem import Problem


@dataclass(frozen=True)
class ModalResult:
    """Modes of a model, sorted by frequency.

    Attributes
    ----------
    eigenvalues : ndarray of complex
        lambda_n = omega_n^2 (1 + i eta_n) [rad^2/s^2].
    frequencies_hz : ndarray
        sqrt(Re lambda_n) / (2 pi) [Hz].
    loss_factors : ndarray
        Im lambda_n / Re lambda_n [-].
    shapes : ndarray of complex
        Columns are the full coordinate vectors q of each mode (axial
        coordinates recovered), normalised to q^T M q = 1.
    n_modes : int
        Ritz functions per field of the model analysed.
    """

    eigenvalues: np.ndarray
    frequencies_hz: np.ndarray
    loss_factors: np.ndarray
    shapes: np.ndarray
    n_modes: int

    @property
    def angular_frequencies(self) -> np.ndarray:
        """omega_n [rad/s]."""
        return 2 * np.pi * self.frequencies_hz


def _massless(M: np.ndarray) -> np.ndarray:
    """Boolean mask of coordinates with no inertia (structurally zero rows of M)."""
    return ~np.any(M != 0.0, axis=1)


def modal_analysis(model: BeamModel, count: int | None = None, *, loss: bool = True) -> ModalResult:
    """Natural frequencies and modal loss factors with the complex core modulus.

    Parameters
    ----------
    model : BeamModel
    count : int, optional
        Number of lowest modes to return (default: all of the model's).
    loss : bool
        False uses the storage modulus only (undamped modes).
    """
    M = model.matrices["M"]
    K = model.complex_stiffness() if loss else model.stiffness.astype(complex)
    z = _massless(M)
    m = ~z
    Kzz, Kzm = K[np.ix_(z, z)], K[np.ix_(z, m)]
    recover = -np.linalg.solve(Kzz, Kzm) if z.any() else np.zeros((0, m.sum()))
    Kc = K[np.ix_(m, m)] + K[np.ix_(m, z)] @ recover
    lam, vec = sla.eig(Kc, M[np.ix_(m, m)])
    order = np.argsort(lam.real)
    lam, vec = lam[order], vec[:, order]
    if count is not None:
        lam, vec = lam[:count], vec[:, :count]
    shapes = np.zeros((M.shape[0], lam.size), dtype=complex)
    shapes[m] = vec
    shapes[z] = recover @ vec
    # Complex-symmetric normalisation q^T M q = 1 (no conjugate), as the sensitivities need.
    shapes /= np.sqrt(np.einsum("ij,ik,kj->j", shapes, M, shapes))
    if np.any(lam.real <= 0):
        raise ArithmeticError("modal_analysis: a non-positive eigenvalue; the supports leave a rigid-body motion")
    return ModalResult(
        eigenvalues=lam,
        frequencies_hz=np.sqrt(lam.real) / (2 * np.pi),
        loss_factors=lam.imag / lam.real,
        shapes=shapes,
        n_modes=model.n_modes,
    )


def eigenvalue_sensitivity(model: BeamModel, parameter: str, count: int = 5) -> np.ndarray:
    """d lambda_n / d parameter [rad^2/s^2 per SI unit] by the eigenvalue
    perturbation formula with matrix derivatives from CasADi AD:
    d lambda = q^T (dK* - lambda dM) q for q^T M q = 1."""
    modes = modal_analysis(model, count)
    d = model.matrix_sensitivities(parameter)
    eta = model.params["eta"]
    dK = d["K_ext"] + d["K_bend"] + (1 + 1j * eta) * d["K_shear"]
    if parameter == "eta":
        dK = dK + 1j * model.matrices["K_shear"]
    out = np.empty(modes.eigenvalues.size, dtype=complex)
    for j, lam in enumerate(modes.eigenvalues):
        q = modes.shapes[:, j]
        out[j] = q @ (dK - lam * d["M"]) @ q
    return out


def frequency_sensitivity(model: BeamModel, parameter: str, count: int = 5) -> np.ndarray:
    """d f_n / d parameter [Hz per SI unit of the parameter]."""
    modes = modal_analysis(model, count)
    dlam = eigenvalue_sensitivity(model, parameter, count)
    omega = modes.angular_frequencies
    return dlam.real / (2 * omega) / (2 * np.pi)


N_MIN, N_MAX, N_STEP = 6, 40, 2


def converged_n_modes(problem: Problem, count: int = 5, tol: float = 1e-5) -> int:
    """Smallest n whose first ``count`` frequencies and loss factors change by
    less than ``tol`` (relative; loss factors relative to max(eta_n, 1e-3))
    when two more functions per field are added. The issue's bar is 1e-4
    against the exact solution; the 10x margin covers the successive-difference
    estimate of the error. One build at N_MAX serves every n (nested basis)."""
    full = BeamModel.build(problem, N_MAX)
    previous = None
    for n in range(max(N_MIN, count + 1), N_MAX + 1, N_STEP):
        r = modal_analysis(full.truncated(n), count)
        current = np.concatenate([r.frequencies_hz, r.loss_factors])
        if previous is not None:
            scale = np.concatenate([r.frequencies_hz, np.maximum(np.abs(r.loss_factors), 1e-3)])
            if np.max(np.abs(current - previous) / scale) < tol:
                return n
        previous = current
    raise ArithmeticError(f"n_modes: no convergence to {tol:g} by n = {N_MAX}; set [discretisation] n_modes")

