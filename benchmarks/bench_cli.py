"""Start-up and end-to-end cost of the command line, CPU beside wall time (issue 19's targets).

Each row runs a fresh interpreter (the way a user meets the command) and reports its CPU time
(user + system of the child) and wall time, as a ratio to a bare ``python -c pass`` measured in the
same run. Also lists which heavy libraries each command imported (``acld-opt modes`` must not pull in
cvxpy or python-control; pint itself imports dask for its dask-array support).

    python benchmarks/bench_cli.py
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time

HEAVY = ("cvxpy", "control", "casadi", "matplotlib", "pint", "dask", "distributed", "pyarrow", "scipy")
TARGETS = {"import acld_opt": 0.2, "acld-opt design": 1.0}  # [s CPU] issue 19

PROBE = """
import sys, io, contextlib
{setup}
print(",".join(m for m in {heavy!r} if m in sys.modules), file=sys.stderr)
"""


def run(setup: str, repeat: int = 3) -> tuple[float, float, str]:
    """(best CPU [s], best wall [s], heavy modules imported) of a child interpreter running ``setup``."""
    best_cpu = best_wall = float("inf")
    loaded = ""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", PROBE.format(setup=setup, heavy=HEAVY)], capture_output=True,
                              text=True, env=env, check=False)  # fmt: skip
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if done.returncode != 0:
            raise SystemExit(f"bench_cli: {setup!r} failed: {done.stderr.strip().splitlines()[-1:]}")
        best_cpu, best_wall = min(best_cpu, cpu), min(best_wall, wall)
        loaded = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else ""
    return best_cpu, best_wall, loaded


def main() -> None:
    cli = "import acld_opt.cli as c\nwith contextlib.redirect_stdout(io.StringIO()): c.main({argv!r})"
    rows = {
        "bare interpreter": "pass",
        "import acld_opt": "import acld_opt",
        "acld-opt modes": cli.format(argv=["modes", "--json"]),
        "acld-opt stability": cli.format(argv=["stability", "--json"]),
        "acld-opt design": cli.format(argv=["design", "--json", "--quiet"]),
    }
    base_cpu, base_wall, _ = run(rows.pop("bare interpreter"), repeat=5)
    print(f"baseline: bare interpreter {base_cpu:.3f} s CPU, {base_wall:.3f} s wall (best of 5)")
    print(f"{'command':<22} {'CPU [s]':>8} {'x bare':>7} {'wall [s]':>9} {'x bare':>7}  target   heavy imports")
    for name, setup in rows.items():
        cpu, wall, loaded = run(setup, repeat=1 if "design" in name else 3)
        target = TARGETS.get(name)
        verdict = "" if target is None else (f"<{target:g} s " + ("met" if cpu < target else "MISSED"))
        print(f"{name:<22} {cpu:8.3f} {cpu / base_cpu:7.1f} {wall:9.3f} {wall / base_wall:7.1f}  {verdict:<12} {loaded}")


if __name__ == "__main__":
    main()
