"""Print the Galerkin-vs-exact convergence table of docs/model.md (markdown).

    .venv/bin/python docs/convergence_table.py
"""

from pathlib import Path

import numpy as np

from acld_opt import load_problem
from acld_opt.analysis.modal import modal_analysis
from acld_opt.physics import exact
from acld_opt.physics.model import BeamModel, converged_n_modes

ROOT = Path(__file__).resolve().parent.parent
NS = (4, 6, 8, 10, 12, 14, 16, 20)


def _interior_patch():
    """The thesis beam with one Table 1 patch over 20-70 mm, both layer ends free."""
    import dataclasses

    from acld_opt.problem.schema import Patch

    t = load_problem(ROOT / "problems" / "thesis_table1.toml")
    cl = dataclasses.replace(t.constraining_layer, root="free", tip="free")
    bare = dataclasses.replace(t, name="thesis beam, patch 20-70 mm", core=None, constraining_layer=None)
    return dataclasses.replace(bare, patches=(Patch(0.02, 0.07, t.core, cl),))


def main() -> None:
    print("| problem | default n | " + " | ".join(f"n = {n}" for n in NS) + " |")
    print("|---|---|" + "---|" * len(NS))
    problems = [load_problem(path) for path in sorted((ROOT / "problems").glob("*.toml"))] + [_interior_patch()]
    for p in problems:
        ref = exact.natural_frequencies(p, 5)
        full = BeamModel.build(p, max(NS))
        cells = []
        for n in NS:
            count = min(5, n)
            r = modal_analysis(full.truncated(n), count)
            ef = np.abs(r.frequencies_hz / ref.frequencies_hz[:count] - 1).max()
            scale = np.maximum(np.abs(ref.loss_factors[:count]), 1e-300)
            el = np.abs(r.loss_factors - ref.loss_factors[:count]).max() / scale.max() if p.has_treatment else 0.0
            cells.append(f"{max(ef, el):.1e}" + ("" if count == 5 else f" ({count})"))
        print(f"| {p.name} | {converged_n_modes(p)} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
