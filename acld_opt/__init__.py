"""acld-opt: feedback design for beams with active constrained layer damping.

problem (data) -> model (CasADi physics) -> analysis / design -> simulate -> results.
"""

import os

# Small dense matrices throughout: BLAS threads only add synchronisation, and under
# load they make small expm/solve calls hundreds of times slower. Effective only if
# numpy is not imported yet; an explicit user setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .problem import Problem, ProblemError, load_problem

__all__ = ["Problem", "ProblemError", "load_problem"]
__version__ = "0.1.0"
