"""acld-opt: feedback design for beams with active constrained layer damping.

problem (data) -> model (CasADi physics) -> analysis / design -> simulate -> results.
"""

from .problem import Problem, ProblemError, load_problem

__all__ = ["Problem", "ProblemError", "load_problem"]
__version__ = "0.1.0"
