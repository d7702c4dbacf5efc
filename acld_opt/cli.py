"""The ``acld-opt`` command line.

Conventions (every command):

* ``--json`` prints the result as JSON on stdout instead of text; ``--output FILE``
  writes the same JSON to FILE. FILE must not exist (nothing a user wrote is
  overwritten) and its directory must be writable: both are checked before the
  run, as is ``design --plots DIR``; files are written only once the whole
  result exists (no partial output if the run stops on an error).
* Exit codes: 0 a result (printed); 1 bad input (problem file, a value found
  invalid after parsing, an output that exists or cannot be written); 2 usage
  (what argparse rejects: unknown options, missing or malformed values, values
  out of their range); 3 the computation ran but gave no valid answer (a design
  that failed, stopped at its time limit or is not certified; a simulation that
  went unstable); 4 an internal error (a bug: please report it). Exits 1, 2 and
  4 print one line ``acld-opt: error: ...`` on stderr naming the option or the
  problem-file key, no traceback; exit 3 prints the full result on stdout (JSON
  or text, marked FAILED), writes --output and --plots, and one such line. A
  simulation that does not settle within its run is a result (exit 0, says so).
* PROBLEM is a TOML file or a bundled problem's name (default ``thesis_table1``;
  ``simulate``: ``plump_steel``).
* Limits: ``--n-modes`` <= 64 (round-off of the Legendre basis, warned above a
  stiffness condition number of 1e12), ``simulate`` <= 2e6 samples per run,
  ``design --max-time`` 300 s by default.
* Progress lines (``[  1.2 s] ...``) and warnings (``acld-opt: warning: ...``)
  go to stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .control.objectives import LAWS as DESIGN_LAWS
from .control.objectives import MAX_DESIGN_MODES, OBJECTIVES
from .problem.reader import load_problem
from .problem.schema import ProblemError

#: Default problems, bundled ones by name (load_problem finds them from any directory).
DEFAULT_PROBLEM = "thesis_table1"
#: simulate needs a bare beam with a bonded film: its default is the seed's steel beam.
DEFAULT_SIMULATE_PROBLEM = "plump_steel"
#: simulate's controller rate [Hz] unless --sample-rate or --continuous: the experiment's.
SIMULATE_SAMPLE_RATE = 1000.0
#: Most Ritz functions per field (acld_opt.physics.model.N_MODES_LIMIT, repeated so that
#: --help needs no CasADi import; tests/test_cli_refusals.py checks they agree).
N_MODES_LIMIT = 64
#: Stiffness condition number above which round-off, not truncation, limits the frequencies.
CONDITION_WARNING = 1e12
#: Wall-time budget of a design's NLP search [s].
DEFAULT_MAX_TIME = 300.0
EXIT_OK, EXIT_INPUT, EXIT_USAGE, EXIT_FAILED, EXIT_INTERNAL = 0, 1, 2, 3, 4


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors: ``acld-opt: error: ...`` and exit 2 (usage)."""

    def error(self, message: str):
        sub = self.prog.split(" ", 1)[1] + ": " if " " in self.prog else ""
        self.exit(EXIT_USAGE, f"acld-opt: error: {sub}{_one_line(message)} (see {self.prog} --help)\n")


@dataclass
class Outcome:
    """What a command computed: the JSON result, its text, and why it failed (exit 3) if it did."""

    result: dict
    text: str
    failure: str | None = None


class _Progress:
    """One stderr line per step, with the elapsed time: visible on anything slower than a second."""

    def __init__(self, quiet: bool):
        import time

        self.quiet, self.t0, self.time = quiet, time.perf_counter(), time.perf_counter

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"[{self.time() - self.t0:5.1f} s] {message}", file=sys.stderr, flush=True)


def _warn(message: str) -> None:
    print(f"acld-opt: warning: {_one_line(message)}", file=sys.stderr, flush=True)


def _one_line(message) -> str:
    return " ".join(str(message).split())


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _int_up_to(limit: int, why: str):
    def convert(text: str) -> int:
        value = _positive_int(text)
        if value > limit:
            raise argparse.ArgumentTypeError(f"must be <= {limit} ({why}), got {value}")
        return value

    return convert


def _design_law(text: str) -> str:
    """--law: a static law of DESIGN_LAWS, ppf, rolloff or order:K (K >= 1)."""
    from .control.compensators import compensator_order, is_dynamic

    if text in DESIGN_LAWS:
        return text
    if not is_dynamic(text):
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(DESIGN_LAWS)}, ppf, rolloff or order:K,"
                                         f" got {text!r}")  # fmt: skip
    try:
        compensator_order(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc).partition(": ")[2]) from None
    return text


def _positive_float(text: str) -> float:
    value = _number(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _nonnegative_float(text: str) -> float:
    value = _number(text)
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0, got {text}")
    return value


def _problem_path(text: str | None, default: str = DEFAULT_PROBLEM) -> str | Path:
    """PROBLEM: a file, or a bundled problem's name; none given: ``default`` (bundled)."""
    return default if text is None else text


def _check_output(path: str | None, option: str = "--output") -> None:
    """--output FILE (or ``option``, e.g. --plot): refuse before the run if FILE exists or its directory
    is not writable."""
    if path is None:
        return
    target = Path(path)
    if target.exists() or target.is_symlink():
        raise FileExistsError(f"{option}: {path} exists; choose another name (nothing was overwritten)")
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"{option}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"{option}: cannot write in {parent}")


def _condition_warning(model) -> None:
    """Warn when round-off in the Ritz basis limits the model's accuracy (large n_modes)."""
    import numpy as np

    K = sum(model.matrices[k] for k in ("K_ext", "K_bend", "K_shear"))
    cond = float(np.linalg.cond(np.real(K)))
    if cond > CONDITION_WARNING:
        _warn(f"n_modes = {model.n_modes}: the stiffness matrix has condition number {cond:.1e}, so round-off"
              " limits the accuracy (mode 1 of thesis_table1 is 2e-8 off the exact solution at 64, 4e-11 at 14);"
              " the bundled problems converge to 1e-4 by n_modes 40")  # fmt: skip


def cmd_modes(args) -> Outcome:
    from .analysis.modal import modal_analysis
    from .physics import exact
    from .physics.model import build_model

    problem = load_problem(_problem_path(args.problem))
    model = build_model(problem, args.n_modes)
    _condition_warning(model)
    count = min(args.count, model.n_modes)
    # the layer whose modulus depends on frequency: the core's material, else a free layer's
    fl = problem.free_layer
    layer = problem.core if problem.core is not None and problem.core.frequency_dependent else (
        fl if fl is not None and fl.material is not None and fl.material.frequency_dependent else None)
    varying = layer is not None
    with _MaterialWarnings():
        if varying:  # the nonlinear eigenproblem, each mode at its own frequency's modulus
            from .analysis.modal import nonlinear_modes

            modes = nonlinear_modes(model, count)
        else:
            modes = modal_analysis(model, count)
        ref = exact.natural_frequencies(problem, count)
    result = {
        "problem": problem.name,
        "frequencies_hz": modes.frequencies_hz.tolist(),
        "loss_factors": modes.loss_factors.tolist(),
        "n_modes": model.n_modes,
        "reference": {"frequencies_hz": list(map(float, ref.frequencies_hz)),
                      "loss_factors": list(map(float, ref.loss_factors))},
    }  # fmt: skip
    failure = None
    if varying:
        result.update(
            material=layer.material.name, converged=modes.converged.tolist(),
            iterations=modes.iterations.tolist(),
            core_modulus_at_mode=[[float(g.real), float(g.imag)] for g in modes.core_modulus],
            modal_strain_energy_loss_factors=modes.mse_loss_factors.tolist(),
        )  # fmt: skip
        result["reference"].update(iterations=ref.iterations.tolist(), converged=ref.converged.tolist(),
                                   core_modulus_at_mode=[[float(g.real), float(g.imag)] for g in ref.core_modulus])  # fmt: skip
        bad = [i + 1 for i in range(count) if not (modes.converged[i] and ref.converged[i])]
        if bad:
            failure = f"modes {bad}: no self-consistent frequency with the core's modulus (not converged)"
    lines = [f"{problem.name}: {problem.description}",
             f"Ritz-Galerkin model, n_modes = {model.n_modes} per field; exact = transfer-matrix solution",
             (f"{'mode':>4} {'f Galerkin [Hz]':>16} {'f exact [Hz]':>14} {'rel.diff':>9}"
              f" {'eta Galerkin':>13} {'eta exact':>10}")]  # fmt: skip
    for i in range(count):
        f, fr = result["frequencies_hz"][i], result["reference"]["frequencies_hz"][i]
        e, er = result["loss_factors"][i], result["reference"]["loss_factors"][i]
        # "z": a loss factor that rounds to zero prints 0.000000, never -0.000000
        lines.append(f"{i + 1:>4} {f:>16.6f} {fr:>14.6f} {abs(f - fr) / fr:>9.1e} {e:>z13.6f} {er:>z10.6f}")
    if varying:
        lines.append(f"{'core' if layer is problem.core else 'free layer'}: material {layer.material.name!r},"
                     " modulus at each mode's own frequency"
                     " (nonlinear eigenproblem; eta MSE = modal strain energy estimate)")  # fmt: skip
        sym = "G" if layer is problem.core else "E"
        lines.append(f"{'mode':>4} {sym + ' real [Pa]':>13} {sym + ' imag [Pa]':>13} {'eta MSE':>9} {'iterations':>10}"
                     " converged")  # fmt: skip
        for i in range(count):
            g = modes.core_modulus[i]
            lines.append(f"{i + 1:>4} {g.real:>13.5e} {g.imag:>z13.5e} {modes.mse_loss_factors[i]:>z9.6f}"
                         f" {modes.iterations[i]:>10d} {'yes' if modes.converged[i] else 'NO'}")  # fmt: skip
    return Outcome(result, "\n".join(lines), failure)


class _MaterialWarnings:
    """Python warnings of a run (a material table held at an end value) as ``acld-opt: warning:`` lines."""

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings(record=True)
        self._log = self._cm.__enter__()
        warnings.simplefilter("always")
        return self

    def __exit__(self, *exc):
        self._cm.__exit__(*exc)
        seen = set()
        for w in self._log:
            text = str(w.message)
            if text not in seen:
                seen.add(text)
                _warn(text)
        return False


def _save_plot(draw, title: str, path) -> str:
    """Draw (``draw()`` returns the axes of one figure) off-screen, title it, write a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = draw()
    axes[0].set_title(title)
    axes[0].figure.savefig(path, dpi=120)
    plt.close(axes[0].figure)
    return f"plot: {path}"


def cmd_frf(args) -> Outcome:
    import numpy as np

    from .analysis.frf import RESOLVED_TOL, frf_response, resolved_band_hz

    if not args.to_hz > args.from_hz:
        raise ValueError(f"--to: must be above --from ({args.from_hz:g} Hz), got {args.to_hz:g}")
    if args.points < 2:
        raise ValueError(f"--points: a band needs at least 2 frequencies, got {args.points}")
    if args.plot is not None:
        _check_output(args.plot, "--plot")
    problem = load_problem(_problem_path(args.problem))
    from .physics.model import build_model

    model = build_model(problem, args.n_modes)
    _condition_warning(model)
    edge = resolved_band_hz(model)
    if args.from_hz > edge:
        raise ValueError(f"--from: {args.from_hz:g}..{args.to_hz:g} Hz lies above the band the model resolves (up"
                         f" to {edge:g} Hz at n_modes = {model.n_modes}: its modes above move by more than"
                         f" {RESOLVED_TOL:g} when two functions per field are dropped); raise --n-modes")  # fmt: skip
    with _MaterialWarnings():
        frf = frf_response(model, np.linspace(args.from_hz, args.to_hz, args.points), output_signal=args.output_signal,
                           reference_points=args.reference_points)  # fmt: skip
    result = frf.to_dict()
    if problem.core is not None and problem.core.material is not None:
        result["material"] = problem.core.material.name
    peak = int(np.argmax(np.where(frf.resolved, frf.magnitude, -np.inf)))  # in the band the model resolves
    beyond = int(np.count_nonzero(~frf.resolved))
    lines = [f"{problem.name}: {problem.description}",
             f"receptance {frf.output_signal} / point force at x = {frf.input_position:g} m, {args.points} points"
             f" {args.from_hz:g}..{args.to_hz:g} Hz; Galerkin (n_modes = {frf.n_modes}, core modulus at every"
             " frequency) beside the exact solution",
             f"largest |H| = {frf.magnitude[peak]:.6e} m/N at {frf.frequencies_hz[peak]:.4f} Hz"
             + (f" (of the {args.points - beyond} resolved frequencies)" if beyond else "")]  # fmt: skip
    if beyond:
        lines.append(f"WARNING: {beyond} of {args.points} frequencies lie above {edge:.6g} Hz, the band the model"
                     f" resolves at n_modes = {frf.n_modes} (its modes above move by more than {RESOLVED_TOL:g} when"
                     " two functions per field are dropped): not resolved, the Galerkin column there is not"
                     " converged; raise --n-modes")  # fmt: skip
    lines.append(f"{'f [Hz]':>12} {'|H| Galerkin [m/N]':>19} {'|H| exact [m/N]':>16} {'rel.diff':>9}")
    for fr, h in zip(frf.reference_frequencies_hz, frf.reference_response):
        hg = frf.response[int(np.searchsorted(frf.frequencies_hz, fr))]
        lines.append(f"{fr:>12.4f} {abs(hg):>19.6e} {abs(h):>16.6e} {abs(hg / h - 1):>9.1e}"
                     + ("  (not resolved)" if fr > edge else ""))  # fmt: skip
    if args.plot is not None:
        lines.append(_save_plot(frf.plot, f"{problem.name}: {frf.output_signal} per unit point force", args.plot))
    return Outcome(result, "\n".join(lines))


def cmd_stability(args) -> Outcome:
    from .analysis.material_fit import time_domain_state_space
    from .analysis.stability import FeedbackLaw, critical_gains, feedback_loop
    from .physics.model import build_model

    problem = load_problem(_problem_path(args.problem))
    model = build_model(problem, args.n_modes)
    _condition_warning(model)
    # Kelvin-Voigt for a constant core; a material core's internal-variable form (docs/materials.md 8.3)
    ss, core = time_domain_state_space(model, ("strain", "point_force"))
    loop = feedback_loop(ss, FeedbackLaw(args.law, args.sign, args.tau))
    res = critical_gains(loop, args.gain_max)
    s = res.sigma
    result = {"problem": problem.name, "n_modes": ss.model.n_modes, "n_states": ss.n_states,
              "time_domain_core": core, **res.to_dict(),
              "convention": "eps = -K y with K = sigma G: G ('gain') the magnitude searched over 0 < G <= gain_max,"
                            " K the signed gain of the design command's convention"}  # fmt: skip
    for c in result["critical_gains"]:
        c["K"] = s * c["gain"]
    result["stable_up_to_K"] = s * res.stable_up_to
    xs, length = res.sensor_position, problem.beam.length
    w = "w(L)" if abs(xs - length) <= 1e-12 * length else f"w({xs:g} m)"
    y = {"displacement": w, "velocity": f"d{w}/dt", "pd": f"({w} + tau d{w}/dt)"}[args.law]
    unit = {"displacement": "1/m", "velocity": "s/m", "pd": "1/m"}[args.law]
    lines = [(f"{problem.name}: {args.law} feedback eps = -K {y}, K = {'+' if s > 0 else '-'}G (sign {args.sign}),"
              f" {'Kelvin-Voigt core' if core == 'kelvin-voigt' else 'core with internal variables'},"
              f" n_modes = {ss.model.n_modes}, {ss.n_states} states; K and G in {unit}"),
             f"open loop {res.open_loop}"]  # fmt: skip
    if core != "kelvin-voigt":
        lines.insert(1, f"time-domain core: {core}")
    if not res.critical_gains:
        lines.append(f"no eigenvalue reaches the imaginary axis for 0 < G <= {args.gain_max:g}")
    for c in res.critical_gains:
        what = "eigenvalues move into Re > 0" if c.destabilising else "eigenvalues return to Re < 0"
        lines.append(f"  G = {c.gain:.10g} (K = {s * c.gain:+.10g}): {c.type} at {c.frequency_rad_s:.6g} rad/s, {what}")
    lines.append(f"stable up to G = {res.stable_up_to:.10g} (K = {s * res.stable_up_to:+.10g} {unit})")
    if res.converged is False:
        lines.append(f"warning: not converged in n_modes: {res.convergence}")
    return Outcome(result, "\n".join(lines))


def cmd_reproduce(args) -> Outcome:
    from .reproduce.thesis_table2 import check_scheme_problem, reproduce_table2

    problem = check_scheme_problem(load_problem(_problem_path(args.problem)))  # refused before the run
    _Progress(False)("running the thesis scheme and the continuous-time model")
    r = reproduce_table2(problem)
    result = r.to_dict()
    lines = [
        f"Thesis Table 2 -- {r.label}",
        "  scheme: static Baz beam each step with the strain of the previous step, eps_k = Kg w_k (opposing),",
        f"  dt = {r.dt:g} s, max |w(L)| over {r.window_periods:g} load periods from rest",
        (f"  calibration: {r.calibration}: c = {r.calibrated_c:.6f} (1/c = {1 / r.calibrated_c:.4f});"
         f" Table 1 would need G2 = {r.equivalent_g2_pa:.4g} Pa or E1 = {r.equivalent_e1_pa:.4g} Pa"),
        f"  continuous: {r.continuous_label}; eps = +Kg w(L) (opposing), steady amplitude at {r.omega:g} rad/s",
        f"{'Kg':>6} {'thesis max w':>13} {'scheme max w':>13} {'continuous':>11}",
    ]
    for row in r.rows:
        scheme = f"{row.scheme_max_w:13.5f}" if not row.scheme_diverges else f"{'diverges':>13}"
        lines.append(f"{row.kg:>6g} {row.thesis_max_w:>13.4f} {scheme} {row.continuous_max_w:>11.6f}")
    lines.append(f"scheme optimum Kg_opt = {r.kg_opt:.4f} (thesis {r.thesis_kg_opt}), attenuation {100 * r.attenuation:.1f}%"
                 f" (thesis {100 * r.thesis_attenuation:.0f}%), blow-up at Kg = 1/c = {r.kg_crit:.4f}")
    inst = r.continuous_instability
    if inst is not None:
        lines.append(f"continuous model, law as printed (eps = -Kg w): loses stability at Kg = {inst.gain:.6g}"
                     f" ({inst.type}, {inst.frequency_rad_s:.4g} rad/s)")
    lines.append(f"continuous model, opposing sign: stable for 0 <= Kg <= {r.continuous_opposing_stable_up_to:g}:"
                 f" {'yes' if r.continuous_opposing_stable else 'NO'}")
    lines.append(r.linear_theory.text())
    return Outcome(result, "\n".join(lines))


def _robust_options(problem, args):
    """The problem with the robust set the options ask for: ``--no-robust`` drops its [robust]
    section, ``--robust-temperatures`` sets the set's temperatures (acld_opt.problem.robust)."""
    from .problem.reader import temperature_of
    from .problem.robust import Robust, check_robust

    if args.no_robust:
        if args.robust_temperatures is not None or args.robust_g2 is not None:
            raise ValueError("--no-robust: not with --robust-g2 or --robust-temperatures")
        return problem.replace(robust=None)
    if args.robust_temperatures is None:
        return problem
    if not args.robust_temperatures.strip():
        raise ValueError("--robust-temperatures: give at least one temperature (T1,T2,...)")
    temps = tuple(temperature_of("--robust-temperatures", t.strip()) for t in args.robust_temperatures.split(","))
    r = problem.robust or Robust(temperatures=temps)
    robust = Robust(temps, r.box, r.problems, r.problem_files)
    try:
        check_robust(problem, robust)
    except ProblemError as exc:
        raise ValueError(f"--robust-temperatures: {str(exc).partition(': ')[2] or exc}") from None
    return problem.replace(robust=robust)


def cmd_design(args) -> Outcome:
    from .control.objectives import DesignSettings
    from .control.report import check_plot_directory, design_report

    if args.plots:
        check_plot_directory(args.plots)
    if args.gains is not None:
        return _gain_matrix_design(args)
    problem = _robust_options(load_problem(_problem_path(args.problem)), args)
    try:
        settings = DesignSettings(objective=args.objective, law=args.law, n_modes=args.design_modes, alpha=args.alpha,
                                  max_time=args.max_time, targeted_modes=args.targeted_modes,
                                  rolloff_order=args.rolloff_order, robust_g2=args.robust_g2)  # fmt: skip
        report = design_report(problem, settings, progress=_Progress(args.quiet), plots=args.plots)
    except ProblemError:
        raise
    except ValueError as exc:  # the design's own checks: name the option
        key, sep, rest = str(exc).partition(":")
        option = {"n_modes": "--design-modes", "alpha": "--alpha", "max_time": "--max-time", "law": "--law",
                  "targeted_modes": "--targeted-modes", "objective": "--objective",
                  "robust_g2": "--robust-g2"}.get(key)  # fmt: skip
        raise ValueError(f"{option}:{rest}" if sep and option else str(exc)) from None
    from .control.compensators import is_dynamic

    report_dict_extra = _problem_record(args.problem)
    if _is_thesis_problem(problem) and not is_dynamic(settings.law):
        from .reproduce.thesis_table2 import LABEL, scheme_optimum

        report.thesis_scheme_kg_opt, report.thesis_label = scheme_optimum()[0], LABEL
    failure = report.failure  # the one verdict: the exit code, the JSON's success/failure and export read it
    core = getattr(getattr(report.plant, "ss", None), "core_description", "kelvin-voigt")
    if core != "kelvin-voigt":  # a material core's internal-variable form (docs/materials.md, section 8)
        report_dict_extra["time_domain_core"] = core
    return Outcome({**report.to_dict(), **report_dict_extra},
                   report.text() + ("" if core == "kelvin-voigt" else f"\ntime-domain core: {core}"), failure)  # fmt: skip


def _gain_matrix_design(args) -> Outcome:
    """``design --gains``: the gain-matrix design of a [[patch]] problem (acld_opt.control.mimo)."""
    from .control.mimo import mimo_report

    given = {"--objective": args.objective != "h2", "--law": args.law != "displacement", "--plots": bool(args.plots),
             "--robust-g2": args.robust_g2 is not None, "--robust-temperatures": args.robust_temperatures is not None}
    bad = [k for k, v in given.items() if v]
    if bad:
        raise ValueError(f"{bad[0]}: not with --gains (a gain-matrix design is h2 with static feedback of the"
                         " [[sensor]] outputs)")  # fmt: skip
    problem = load_problem(_problem_path(args.problem))
    if not problem.patches:
        raise ProblemError("--gains: needs a problem with [[patch]] treatments (one strain input per patch)")
    say = _Progress(args.quiet)
    report = mimo_report(problem, args.gains, n_modes=args.design_modes or 4, alpha=args.alpha, progress=say)
    # the problem's text, as the single-input design file: acld-opt export rebuilds the models from it
    return Outcome({**report.to_dict(), **_problem_record(args.problem)}, report.text(), report.failure())


def _problem_record(given) -> dict:
    """The problem file's text in the design JSON (and that of the files its [robust] section lists),
    so that ``acld-opt export`` can rebuild the plant from any directory."""
    from .control.export import problem_record

    return problem_record(_problem_path(given))


def cmd_export(args) -> Outcome:
    from .control.export import check_output_directory, export_design, write_files

    formats = tuple(dict.fromkeys(args.format or ["json"]))
    check_output_directory(args.output_dir, formats)
    try:
        result, files = export_design(args.design, args.sample_rate, formats, args.method, args.allow_aliasing,
                                      progress=_Progress(args.quiet), allow_failed=args.allow_failed)  # fmt: skip
    except ProblemError:
        raise
    except ValueError as exc:
        raise ValueError(_one_line(exc)) from None
    c = result["sampled_check"]
    result["files"] = write_files(args.output_dir, files)
    rel = c["sampled_vs_continuous_relative"]
    lines = [(f"{result['problem']}: {result['objective_name']} / {result['law']} controller at {args.sample_rate:g} Hz"
              f" ({result['discretisation']}), {c['delay_samples']} sample of computation delay, full-order model"),
             (f"  sampled-data loop: {'stable' if c['stable'] else 'UNSTABLE'} (spectral radius {c['spectral_radius']:.9g});"
              f" decay rate {c['decay_rate']:.4g} 1/s (continuous {c['continuous_decay_rate']:.4g} 1/s)")]  # fmt: skip
    if c["sampled_objective"] is not None:
        lines.append(f"  h2: sampled {c['sampled_objective']:.6g}, continuous full model {c['continuous_full_model_objective']:.6g}"
                     f" ({100 * rel:+.3g} %), design {c['design_objective']:.6g} m^2 s")
    if result["aliasing_allowed"] and args.sample_rate < 2 * result["highest_kept_mode_hz"]:
        _warn(f"--sample-rate {args.sample_rate:g} Hz aliases the kept mode at {result['highest_kept_mode_hz']:.6g} Hz"
              " (--allow-aliasing)")  # fmt: skip
    if result.get("design_failure"):
        lines.insert(1, f"  FAILED DESIGN exported (--allow-failed): {result['design_failure']}")
        _warn(f"exporting a design that did not succeed (--allow-failed): {result['design_failure']}")
    lines += [f"  wrote {f}" for f in result["files"]]
    failure = None if c["stable"] else f"the sampled-data loop is unstable at {args.sample_rate:g} Hz"
    return Outcome(result, "\n".join(lines), failure)


def _is_thesis_problem(problem) -> bool:
    """The bundled thesis beam itself (not a copy with other supports or values)."""
    from .reproduce.thesis_table2 import DEFAULT_PROBLEM

    return problem == load_problem(DEFAULT_PROBLEM)


def cmd_simulate(args) -> Outcome:
    from .reproduce.plump import damper_plant, run_damper, seed_initial_condition

    if args.controller != "bang-bang":
        raise ValueError(f"--controller: only 'bang-bang' is available, got {args.controller!r}")
    problem = load_problem(_problem_path(args.problem, DEFAULT_SIMULATE_PROBLEM))
    if problem.actuator is None or problem.has_treatment:
        raise ProblemError(f"{problem.name}: the bang-bang damper needs a bare beam with a bonded-film [actuator]"
                           " (tip moment), e.g. the bundled plump_steel")  # fmt: skip
    if args.tip_deflection is None and not seed_initial_condition(problem, args.mode):
        raise ProblemError(f"--tip-deflection: the seed gives no initial condition for mode {args.mode} of"
                           f" {problem.name!r}; give the release amplitude with --tip-deflection M")  # fmt: skip
    rate = None if args.continuous else (args.sample_rate or SIMULATE_SAMPLE_RATE)
    try:
        result = run_damper(problem, args.vc, mode=args.mode, sample_rate=rate, sensor=args.sensor,
                            tip_deflection=args.tip_deflection, t_end=args.t_end,
                            progress=_Progress(False))  # fmt: skip
    except ProblemError:
        raise
    except ValueError as exc:
        raise ValueError(_as_options(str(exc))) from None
    out = result.to_dict()
    # The damper's plant is a bare beam (refused above otherwise): no core, so no core model to choose;
    # its size is that of the plant run_damper built (same problem, default Ritz functions).
    out["n_states"] = int(damper_plant(problem)[0].A.shape[0])
    out["time_domain_core"] = "none (bare beam with a bonded film)"
    units = out["envelope_units"]
    run_s = out["run_length_s"]
    lines = [f"{problem.name}: {out['label']}",
             f"  plant: {out['n_states']} states, {out['time_domain_core']}",
             f"  v = -{args.vc:g} V sgn({out['sensor']}), "
             + (f"sampled at {rate:g} Hz" if rate else "continuous (event location)")
             + f", mode {args.mode} ({out['frequency_hz']:.4g} Hz), alpha = {out['moment_constant_N_m_per_V']:.3g} N m/V"]  # fmt: skip
    if result.linear_theory is not None:
        lines.append(f"  {result.linear_theory.text()}")
    if out["settling_time_s"] is not None:
        lines.append(f"  settling time {out['settling_time_s']:.3f} s ({out['settling_definition']})")
    else:
        lines.append(f"  did not settle within {run_s:.4g} s: |{out['envelope_output']}| still exceeds"
                     f" {out['settle_fraction']:g} of its initial value at the end of the run (residual amplitude"
                     f" {out['residual_amplitude']:.3g} {units}, threshold"
                     f" {out['settle_fraction'] * out['initial_amplitude']:.3g} {units}); --t-end runs longer")  # fmt: skip
    if rate and rate < 2 * out["frequency_hz"]:
        _warn(f"--sample-rate {rate:g} Hz is below twice mode {args.mode}'s {out['frequency_hz']:.4g} Hz: the sampled"
              " sign law cannot follow the mode (aliasing)")  # fmt: skip
    eta = out["equivalent_loss_factor"]
    for amp, value in eta[:: max(1, len(eta) // 8)]:
        lines.append(f"  amplitude {amp:.4g} {units}: equivalent loss factor {value:z.4f}")
    failure = None
    if out["status"] != "completed":
        failure = f"simulation {out['status']}: the run stopped before its end"
    return Outcome(out, "\n".join(lines), failure)


#: Python keyword names in library messages, as the CLI options that set them.
_OPTIONS = {"vc": "--vc", "sample_rate": "--sample-rate", "mode": "--mode", "sensor": "--sensor",
            "tip_deflection": "--tip-deflection", "t_end": "--t-end"}  # fmt: skip


def _band(text: str) -> tuple[float, float]:
    """--band F1:F2 [Hz], 0 < F1 < F2."""
    rule = "must be F1:F2 in Hz with 0 < F1 < F2 (e.g. 10:10000)"
    lo, sep, hi = text.partition(":")
    try:
        f1, f2 = float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{rule}, got {text!r}") from None
    if not (sep and 0 < f1 < f2 and math.isfinite(f2)):
        raise argparse.ArgumentTypeError(f"{rule}, got {text!r}")
    return f1, f2


def cmd_material(args) -> Outcome:
    """``material fit``: an internal-variable law fitted to a material over a band."""
    from .analysis.material_fit import fit_material
    from .problem.reader import load_material

    if args.plot is not None:
        _check_output(args.plot, "--plot")
    material = load_material(args.material, Path.cwd(), where="MATERIAL")
    with _MaterialWarnings():
        fit = fit_material(material, args.model, args.terms, args.band)
    result = fit.to_dict()
    coeffs = result["coefficients"]
    lines = [(f"{'' if fit.success else 'FAILED (not converged): '}material {fit.name!r}: {args.model.upper()} law,"
              f" {fit.terms} terms, least squares on log G' and eta at {fit.frequencies_hz.size} points over"
              f" {fit.band_hz[0]:g}..{fit.band_hz[1]:g} Hz ({fit.seconds:.2f} s)"),
             (f"optimiser: {'converged' if fit.success else 'NOT converged'} ({fit.message}); residual (half the sum"
              f" of squares) {fit.cost:.6g}"),
             "coefficients (SI): " + "; ".join(f"{k} = {v:.6g}" if isinstance(v, float)
                                               else f"{k} = [{', '.join(f'{x:.6g}' for x in v)}]"
                                               for k, v in coeffs.items()),
             f"max error: storage {fit.storage_error:.2e} (relative), loss factor {fit.loss_factor_error:.2e} (absolute)",
             f"{'decade [Hz]':>22} {'storage err':>12} {'eta err':>10}"]  # fmt: skip
    for d in fit.per_decade:
        lines.append(f"{d['from_hz']:>10.4g}..{d['to_hz']:<10.4g} {d['storage_error']:>12.2e} {d['loss_factor_error']:>10.2e}")
    lines.append(f"passive: min loss factor {fit.min_loss_factor:z.3e} over 1e-3..1e6 Hz (coefficients > 0)")
    failure = None if fit.min_loss_factor >= 0 else "the fitted law is not passive (negative loss factor)"
    if not fit.success:  # a fit that did not converge is no answer (docs/materials.md, section 8.1)
        zeta = getattr(fit.law, "zeta", ())
        drift = (f"; its terms drift towards overdamped ones (zeta up to {max(zeta):.3g}), in whose limit a GHM term"
                 " is an ADF term: --model adf" if zeta and max(zeta) > 1 else "")  # fmt: skip
        failure = f"material fit: the {args.model.upper()} fit did not converge ({fit.message}){drift}"
    if args.plot is not None:
        lines.append(_save_plot(fit.plot, f"{fit.name}: {args.model.upper()} fit, {fit.terms} terms", args.plot))
    return Outcome(result, "\n".join(lines), failure)


def _as_options(message: str) -> str:
    key, sep, rest = message.partition(":")
    return f"{_OPTIONS[key]}:{rest}" if sep and key in _OPTIONS else message


def _add_problem(parser, default: str = DEFAULT_PROBLEM) -> None:
    parser.add_argument("problem", nargs="?", metavar="PROBLEM",
                        help=f"problem TOML file or bundled problem name (default: the bundled {default})")  # fmt: skip


def _add_output(parser) -> None:
    parser.add_argument("--json", action="store_true", help="print the result as JSON on stdout instead of text")
    parser.add_argument("--output", default=None, metavar="FILE",
                        help="also write the JSON result to FILE (must not exist; checked before the run)")  # fmt: skip


def _version() -> str:
    from . import __version__

    return f"acld-opt {__version__}"


def _study_workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number >= 1, got {text!r}") from None
    if not 1 <= value <= 1024:
        raise argparse.ArgumentTypeError(f"must be a whole number in [1, 1024], got {value}")
    return value


def _add_study_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``study`` to the subcommands of the ``acld-opt`` parser; returns its parser."""
    p = subparsers.add_parser(
        "study",
        help="run a design study (parameters varied over a grid, a list or a Latin hypercube)",
        description="Run the cases of a study file (studies/README.md) and write one Parquet results file, chunk by"
        " chunk: an interrupted study run again skips what is done and gives the same file. Serial by default;"
        " --workers N on a local Dask cluster, --scheduler ADDR on an existing one. Failed cases are recorded"
        " (status and message columns), not fatal.",
    )
    p.add_argument("study", metavar="STUDY.toml", help="the study file")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_study_workers, default=None, metavar="N",
                       help="evaluate on a local Dask cluster of N worker processes (default: serial; more than"
                            " the machine's CPUs are capped to them, with a warning)")
    where.add_argument("--scheduler", default=None, metavar="ADDR",
                       help="evaluate on the Dask cluster whose scheduler is at ADDR (tcp://host:8786)")
    p.add_argument("--output", dest="results", default=None, metavar="PATH",
                   help="results file (default: [study] output, else STUDY.parquet beside the study file); one of"
                        " another study is never overwritten")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="also write a PNG plot of the results to FILE (must not exist; checked before the run)")
    p.set_defaults(run=cmd_study, output=None, json=False)
    return p


def cmd_study(args):
    """Run ``args.study`` (``studies/README.md``); the results file is ``--output`` (dest
    ``results``: a Parquet file, not the JSON of the other commands)."""
    import warnings

    from .study import describe, load_study, plot_study, run_study

    plot = Path(args.plot) if getattr(args, "plot", None) else None
    if plot is not None:
        if plot.exists():
            raise ProblemError(f"--plot: {plot} exists; choose another name (nothing was overwritten)")
        if not (plot.parent if str(plot.parent) else Path(".")).is_dir():
            raise ProblemError(f"--plot: directory {plot.parent} does not exist")
    study = load_study(args.study)
    t0 = time.perf_counter()
    with warnings.catch_warnings():  # a warning of the run (e.g. workers capped) as one line, when it happens
        warnings.showwarning = lambda message, *rest, **kw: _warn(str(message))
        results = run_study(study, workers=args.workers, scheduler=args.scheduler, output=args.results,
                            quiet=args.quiet)  # fmt: skip
    seconds = time.perf_counter() - t0
    if plot is not None:
        plot_study(results, path=plot)
    result = {"study": results.name, "hash": results.hash, "results": str(results.path), "cases": results.n_cases,
              "failed": [{"case": c, "message": m} for c, m in results.failed], "seconds": seconds,
              "plot": str(plot) if plot is not None else None}  # fmt: skip
    text = describe(results, seconds) + (f"\nplot -> {plot}" if plot is not None else "")
    return Outcome(result, text)


def _treatment_modes(text: str) -> tuple[tuple[int, ...], tuple[float, ...] | None]:
    """--modes: ``1,2,3`` (equal weights) or ``1:0.5,2:0.3,3:0.2`` (mode:weight)."""
    modes, weights = [], []
    for part in text.split(","):
        mode, sep, weight = part.strip().partition(":")
        try:
            modes.append(int(mode))
            weights.append(float(weight) if sep else 1.0)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be modes like 1,2,3 or 1:0.5,2:0.5, got {text!r}") from None
    if any(m < 1 or m > 20 for m in modes) or len(set(modes)) != len(modes):
        raise argparse.ArgumentTypeError(f"modes must be distinct whole numbers in 1..20, got {text!r}")
    if not all(math.isfinite(w) and w >= 0 for w in weights) or not sum(weights) > 0:
        raise argparse.ArgumentTypeError(f"weights must be finite, >= 0 and not all zero, got {text!r}")
    return tuple(modes), tuple(weights)


def _treatment_vary(text: str) -> tuple[str, ...]:
    from .control.treatment import QUANTITIES

    parts = tuple(dict.fromkeys(p.strip() for p in text.split(",")))
    bad = [p for p in parts if p not in QUANTITIES]
    if bad or not parts:
        raise argparse.ArgumentTypeError(f"choose from {', '.join(QUANTITIES)} (comma separated), got {text!r}")
    return parts


def _thickness_range(text: str) -> tuple[float, float]:
    lo, sep, hi = text.partition(":")
    try:
        lo_v, hi_v = float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be MIN:MAX in m, e.g. 1e-4:5e-4, got {text!r}") from None
    if not (sep and 0 < lo_v < hi_v <= 0.01 and math.isfinite(hi_v)):
        raise argparse.ArgumentTypeError(f"must be MIN:MAX in m with 0 < MIN < MAX <= 0.01, got {text!r}")
    return lo_v, hi_v


def _treatment_grid(text: str) -> int:
    value = _positive_int(text)
    if not 3 <= value <= 61:
        raise argparse.ArgumentTypeError(f"must be a whole number in [3, 61] (a check grid, not a search), got {value}")
    return value


def _fraction_below_quarter(text: str) -> float:
    value = _positive_float(text)
    if not value < 0.25:
        raise argparse.ArgumentTypeError(f"must be a fraction of L in (0, 0.25), got {text}")
    return value


def _add_treatment_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``treatment`` (acld_opt.control.treatment) to the subcommands; returns its parser."""
    p = subparsers.add_parser(
        "treatment",
        help="optimise the ACLD patches' positions, lengths and thicknesses (passive loss factors or co-design)",
        description="Optimise the [[patch]] geometry of PROBLEM (start, length, core and constraining-layer"
        " thickness) within bounds, a mass budget and the starting layout (patches in order, none overlapping,"
        " each patch and gap at least --min-segment L): passive, the weighted modal loss factors (SLSQP, AD"
        " gradients of the complex eigenvalues); codesign, the h2 of acld-opt design over geometry and gain"
        " (gain inner by the Lyapunov-constrained NLP, certified by the LMI and simulated). Reports the start,"
        " the optimum, full coverage and the bare beam, and checks the optimum against grid slices through it.",
    )
    _add_problem(p, "cantilever_two_patches")
    p.add_argument("--objective", choices=("passive", "codesign"), default="passive",
                   help="passive: weighted modal loss factors (default); codesign: closed-loop h2 with the gain")
    p.add_argument("--modes", type=_treatment_modes, default=((1, 2, 3), None), metavar="M[:W],...",
                   help="modes whose loss factors count, with optional weights (default 1,2,3, equal)")
    p.add_argument("--vary", type=_treatment_vary, default=None, metavar="Q,...",
                   help="design variables: start, length, core, constraining (default: all for passive, start,length"
                        " for codesign)")
    p.add_argument("--core-thickness", type=_thickness_range, default=None, metavar="MIN:MAX",
                   help="bounds on every core thickness [m] (default 0.5..2 x each patch's)")
    p.add_argument("--constraining-thickness", type=_thickness_range, default=None, metavar="MIN:MAX",
                   help="bounds on every constraining-layer thickness [m] (default 0.5..2 x each patch's)")
    p.add_argument("--mass-budget", type=_positive_float, default=None, metavar="KG",
                   help="largest added mass of the treatment [kg] (default: the starting treatment's)")
    p.add_argument("--min-segment", type=_fraction_below_quarter, default=0.02, metavar="FRACTION",
                   help="shortest patch and bare gap as a fraction of L, below 0.25 (default 0.02)")
    p.add_argument("--grid", type=_treatment_grid, default=None, metavar="N",
                   help="points per axis of the check grid, 3..61 (default 9 passive, 3 codesign)")
    p.add_argument("--design-modes", type=_int_up_to(MAX_DESIGN_MODES, "the NLP carries P as n^2 unknowns"),
                   default=4, metavar="N", help="modes of the design model for codesign (default 4)")
    p.add_argument("--n-modes", type=_int_up_to(N_MODES_LIMIT, "round-off in the Legendre basis"), default=None,
                   metavar="N", help="Ritz functions per field and segment (default: the problem's, else converged)")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="write the objective over each grid slice (start x length, thicknesses), the optimum marked")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    _add_output(p)
    p.set_defaults(run=cmd_treatment)
    return p


def cmd_treatment(args) -> Outcome:
    """``acld-opt treatment``: :func:`acld_opt.control.treatment.design_treatment` and its report."""
    from .control.treatment import TreatmentSettings, check_plot_directory, design_treatment, write_plots

    if args.plots:
        check_plot_directory(args.plots)
    problem = load_problem(_problem_path(args.problem, "cantilever_two_patches"))
    codesign = args.objective == "codesign"
    modes, weights = args.modes
    try:
        settings = TreatmentSettings(
            objective=args.objective, modes=modes, weights=weights,
            vary=args.vary or (("start", "length") if codesign else ("start", "length", "core", "constraining")),
            core_bounds=args.core_thickness, constraining_bounds=args.constraining_thickness,
            mass_budget=args.mass_budget, min_segment=args.min_segment,
            grid=args.grid or (3 if codesign else 9), design_modes=args.design_modes)  # fmt: skip
        result = design_treatment(problem, settings, progress=_Progress(args.quiet), n_modes=args.n_modes)
    except ProblemError:
        raise
    except ValueError as exc:  # the settings' and the space's own checks: name the option
        key, sep, rest = str(exc).partition(":")
        option = {"mass_budget": "--mass-budget", "min_segment": "--min-segment", "vary": "--vary",
                  "modes": "--modes", "core_bounds": "--core-thickness", "grid": "--grid",
                  "constraining_bounds": "--constraining-thickness"}.get(key)  # fmt: skip
        raise ValueError(f"{option}:{rest}" if sep and option else str(exc)) from None
    text = result.text()
    if args.plots:
        Path(args.plots).mkdir(parents=True, exist_ok=True)
        text += "\n" + "\n".join(f"plot: {p}" for p in write_plots(result, args.plots))
    failure = None if result.success else f"treatment design failed: {result.status}"
    return Outcome({**result.to_dict(), "problem": problem.name}, text, failure)


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="acld-opt",
        description="Feedback design for beams with active constrained layer damping (ACLD).",
        epilog="Exit codes: 0 result, 1 bad input, 2 usage, 3 the computation gave no valid answer (design failed,"
        " not certified or stopped at its time limit; simulation unstable), 4 internal error. Errors are one line on"
        " stderr.",
    )
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    modes = sub.add_parser(
        "modes",
        help="natural frequencies and modal loss factors, Galerkin beside the exact solution",
        description="Natural frequencies [Hz] and modal loss factors (complex core modulus) of the "
        "Ritz-Galerkin model beside the exact transfer-matrix solution.",
    )
    _add_problem(modes)
    n_modes_help = (f"Ritz functions per field, 1..{N_MODES_LIMIT} (default: the problem's, else converged to 1e-4;"
                    f" above {N_MODES_LIMIT} round-off in the Legendre basis, not truncation, limits the accuracy)")
    n_modes_type = _int_up_to(N_MODES_LIMIT, "round-off in the Legendre basis limits the accuracy beyond")
    modes.add_argument("--n-modes", type=n_modes_type, default=None, metavar="N", help=n_modes_help)
    modes.add_argument("--count", type=_int_up_to(N_MODES_LIMIT, "the model's functions per field"), default=5,
                       metavar="K", help="modes to list (default 5)")  # fmt: skip
    _add_output(modes)
    modes.set_defaults(run=cmd_modes)

    frf = sub.add_parser(
        "frf",
        help="frequency response (receptance) with the core's modulus at every frequency",
        description="Receptance [m/N] from a unit point force at the load position ([excitation] position;"
        " default the tip of a clamped-free beam, midspan otherwise) to a displacement, at --points frequencies"
        " evenly spaced from --from to --to Hz: the Galerkin model with the core's modulus G*(omega) evaluated at"
        " every frequency (direct method), and the exact transfer-matrix solution at a few of them.",
    )
    _add_problem(frf)
    frf.add_argument("--from", dest="from_hz", type=_nonnegative_float, required=True, metavar="F1",
                     help="lowest frequency [Hz]")  # fmt: skip
    frf.add_argument("--to", dest="to_hz", type=_positive_float, required=True, metavar="F2", help="highest frequency [Hz]")
    frf.add_argument("--points", type=_int_up_to(100000, "one dense solve each"), default=400, metavar="N",
                     help="frequencies (default 400)")  # fmt: skip
    frf.add_argument("--output-signal", choices=("tip_displacement", "sensor_displacement", "load_displacement"),
                     default=None,
                     help="w(L) (clamped-free), w at [beam] sensor_position (default: the problem's sensor, the tip"
                     " of a clamped-free beam, midspan otherwise), or w at the load (driving point)")  # fmt: skip
    frf.add_argument("--reference-points", type=_int_up_to(200, "each is an exact solve"), default=5, metavar="K",
                     help="frequencies with the exact solution beside (default 5, spread over the band)")  # fmt: skip
    frf.add_argument("--n-modes", type=n_modes_type, default=None, metavar="N", help=n_modes_help)
    frf.add_argument("--plot", default=None, metavar="FILE", help="write a magnitude/phase plot (PNG) to FILE (must not exist)")
    _add_output(frf)
    frf.set_defaults(run=cmd_frf)

    stab = sub.add_parser(
        "stability",
        help="critical gains of static feedback on the piezo strain",
        description="Critical gains (flutter or divergence) of eps = -K y with K = sigma G for 0 < G <= GAIN_MAX, "
        "on the continuous-time model (K signed as in the design command): the Kelvin-Voigt core for a constant "
        "core or a material with a reference frequency, else the material's internal-variable form (GHM, ADF or "
        "Prony as given, or an ADF law fitted to a table or fractional law; the output says which and the state count). "
        "--sign printed is the thesis's eq 32 as printed (sigma = +1, eps = -G w); opposing is the sign that "
        "opposes deflection (sigma = sign(dw(L)/deps) = -1).",
    )
    _add_problem(stab)
    stab.add_argument("--law", choices=("displacement", "velocity", "pd"), default="displacement",
                      help="fed-back output: w(L), w_t(L) or w(L) + tau w_t(L)")  # fmt: skip
    stab.add_argument("--sign", choices=("opposing", "printed"), default="opposing", help="feedback sign")
    stab.add_argument("--gain-max", type=_positive_float, default=50.0, metavar="G",
                      help="largest gain magnitude searched [strain per unit output: 1/m, s/m] (default 50)")  # fmt: skip
    stab.add_argument("--tau", type=_positive_float, default=None, metavar="S",
                      help="PD rate weight [s] (default 1/omega_1)")  # fmt: skip
    stab.add_argument("--n-modes", type=n_modes_type, default=None, metavar="N", help=n_modes_help)
    _add_output(stab)
    stab.set_defaults(run=cmd_stability)

    des = sub.add_parser(
        "design",
        help="design, certify and check a feedback gain (the main job)",
        description="Optimise static feedback gains eps = -K y on the continuous-time model (Lyapunov-constrained"
        " NLP, IPOPT), certify them at the requested decay margin by an LMI (cvxpy), check the objective with the"
        " simulator, and compare with LQR and the collocation bound (and, on thesis_table1, the thesis scheme's"
        " optimum). Exits 3 when the design fails, is not certified or stops at --max-time.",
    )
    _add_problem(des)
    des.add_argument("--objective", choices=OBJECTIVES, default="h2",
                     help="h2: ||w(L)||^2 + r ||eps||^2 after a load impulse [m^2 s] (default); amplitude at the"
                          " excitation frequency [m] (needs max_strain); harmonic: |w(L)|^2 + r |eps|^2 there [m^2];"
                          " peak over a band [m]; decay rate [1/s]; hinf: the H-infinity norm over all frequencies"
                          " [m], certified by the bounded-real lemma")  # fmt: skip
    des.add_argument("--law", type=_design_law, default="displacement", metavar="LAW",
                     help=f"fed-back output(s): eps = -K y with LAW one of {', '.join(DESIGN_LAWS)} (default"
                          " displacement: y = w(L), K in 1/m); or a fixed-order dynamic compensator: ppf (one"
                          " positive-position filter per targeted mode), rolloff (velocity feedback through a"
                          " low-pass), order:K (any order-K compensator on w(L), K >= 1)")  # fmt: skip
    des.add_argument("--targeted-modes", type=_int_up_to(MAX_DESIGN_MODES, "the design model's modes"), default=1,
                     metavar="N", help="--law ppf: one filter on each of the first N modes (default 1)")  # fmt: skip
    des.add_argument("--rolloff-order", type=int, choices=(1, 2), default=2,
                     help="--law rolloff: order of the velocity low-pass (default 2)")  # fmt: skip
    des.add_argument("--robust-g2", type=_positive_float, default=None, metavar="PCT",
                     help="robust h2 design: one gain set for the core's G2 at -PCT %%, nominal and +PCT %%"
                          " (one Lyapunov matrix each), the worst case minimised; static laws")  # fmt: skip
    des.add_argument("--robust-temperatures", default=None, metavar="T1,T2,...",
                     help="robust h2 design over these core temperatures (K, or with units: '0 degC,40 degC'; a core"
                          " material with a shift law), besides the nominal plant; replaces the [robust] section's")  # fmt: skip
    des.add_argument("--no-robust", action="store_true",
                     help="ignore the problem's [robust] section: the nominal design only")  # fmt: skip
    des.add_argument("--gains", choices=("decentralised", "full"), default=None,
                     help="[[patch]] problems: a gain matrix u = -K y, one strain input per patch, the [[sensor]]"
                          " outputs; decentralised (patch k fed by sensor k) or full, the other beside it"
                          " (h2 objective; docs/design.md)")  # fmt: skip
    des.add_argument("--alpha", type=_nonnegative_float, default=0.0, metavar="A",
                     help="required decay margin [1/s]: the design and its certificate have A_cl + alpha I Hurwitz"
                          " (default 0)")  # fmt: skip
    des.add_argument("--design-modes", type=_int_up_to(MAX_DESIGN_MODES, "the NLP grows as its square"), default=4,
                     metavar="N", help=f"bending modes in the design model, 1..{MAX_DESIGN_MODES} (default 4)")  # fmt: skip
    des.add_argument("--max-time", type=_positive_float, default=DEFAULT_MAX_TIME, metavar="SECONDS",
                     help=f"wall-time limit of the NLP search [s] (default {DEFAULT_MAX_TIME:g}); a search stopped"
                          " by it is reported as failed ('stopped at the time limit')")  # fmt: skip
    _add_output(des)
    des.add_argument("--plots", default=None, metavar="DIR",
                     help="write PNG plots to DIR (none of them may exist; checked before the run)")  # fmt: skip
    des.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    des.set_defaults(run=cmd_design)

    exp = sub.add_parser(
        "export",
        help="discretise a design's controller for a real-time loop and write it (JSON, python-control, C)",
        description="Read DESIGN.json (acld-opt design --output FILE), discretise its controller at --sample-rate"
        " (a static gain unchanged; a dynamic compensator by Tustin or ZOH), recheck the sampled-data loop on the"
        " full-order model with one sample of computation delay (stability, decay rate, h2 against the continuous"
        " design) and write it to --output DIR: controller.json, controller.py (a python-control StateSpace with dt),"
        " C (acld_controller.h/.c with acld_step(state, measurement) -> command around CasADi's generated code)."
        " A gain-matrix design (design --gains) exports u = -K y: acld_step(state, measurement, command) writes"
        " one command per patch. A design that did not succeed (failed, not certified, spilled over) is refused"
        " unless --allow-failed."
        " Exits 3 when the sampled-data loop is unstable (the files are still written, marked).",
    )
    exp.add_argument("design", metavar="DESIGN.json", help="a file written by acld-opt design --output FILE")
    exp.add_argument("--sample-rate", type=_positive_float, required=True, metavar="HZ",
                     help="controller rate [Hz]; at least twice the highest kept mode's frequency")  # fmt: skip
    exp.add_argument("--format", action="append", choices=("json", "c", "python"), default=None,
                     help="what to write (repeat for several; default json)")  # fmt: skip
    exp.add_argument("--output", dest="output_dir", required=True, metavar="DIR",
                     help="directory for the files (none of them may exist; checked before the run)")  # fmt: skip
    exp.add_argument("--method", choices=("tustin", "zoh"), default="tustin",
                     help="discretisation of a dynamic compensator (default tustin)")  # fmt: skip
    exp.add_argument("--allow-aliasing", action="store_true",
                     help="accept a rate below twice the highest kept mode's frequency (warned)")  # fmt: skip
    exp.add_argument("--allow-failed", action="store_true",
                     help="export a design that did not succeed (its file's success is false: failed, not"
                          " certified, spilled over or stopped at --max-time); warned, and the files say why")  # fmt: skip
    exp.add_argument("--json", action="store_true", help="print the result as JSON on stdout instead of text")
    exp.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    exp.set_defaults(run=cmd_export, output=None)

    rep = sub.add_parser(
        "reproduce",
        help="reproduce a table of a seed document (labelled as a reproduction)",
        description="Reproduce a published table. thesis-table2: the ACLD thesis's Table 2 by its own "
        "simulation scheme (one calibrated sensitivity, named and reported) beside the continuous-time model.",
    )
    rep.add_argument("table", choices=("thesis-table2",), help="which table")
    rep.add_argument("--problem", default=None, metavar="PROBLEM",
                     help=f"problem file or bundled name (default: the bundled {DEFAULT_PROBLEM})")  # fmt: skip
    _add_output(rep)
    rep.set_defaults(run=cmd_reproduce)

    simu = sub.add_parser(
        "simulate",
        help="simulate a nonlinear damper (Plump's Lyapunov bang-bang law) in free decay",
        description="Free decay of a bare beam with a bonded-film actuator under v = -Vc sgn(w_xt(L)) "
        "(Plump's Lyapunov damper), sampled at 1 kHz as in the experiment or continuous; prints the "
        "settling time (or that the run did not settle within its length), the decay envelope and the "
        "equivalent loss factor against amplitude. A run that does not settle is a result (exit 0); a run "
        "that goes unstable exits 3.",
    )
    _add_problem(simu, DEFAULT_SIMULATE_PROBLEM)
    simu.add_argument("--controller", default="bang-bang", choices=("bang-bang",), help="the control law")
    simu.add_argument("--vc", type=_nonnegative_float, required=True, metavar="V", help="control amplitude Vc [V]")
    simu.add_argument("--mode", type=_int_up_to(6, "the damper plant has 6 Ritz functions"), default=1, metavar="N",
                      help="mode released (default 1)")  # fmt: skip
    simu.add_argument("--tip-deflection", type=_positive_float, default=None, metavar="M",
                      help="initial tip deflection [m] of the released mode (default: the seed's, where it gives one);"
                           " flagged beyond 0.1 L and refused beyond 0.2 L, the reach of the model's linear beam"
                           " theory (there the linear tip deflection of a tip-loaded cantilever is 1 %% and 4 %% above"
                           " the large-deflection one; README, small-deflection linear theory)")  # fmt: skip
    timing = simu.add_mutually_exclusive_group()
    timing.add_argument("--sample-rate", type=_positive_float, default=None, metavar="HZ",
                        help=f"controller rate with a zero-order hold [Hz] (default {SIMULATE_SAMPLE_RATE:g}, as in the"
                             " experiment); the run may have at most 2e6 samples")  # fmt: skip
    timing.add_argument("--continuous", action="store_true", help="continuous law with event location instead")
    simu.add_argument("--t-end", type=_positive_float, default=None, metavar="S",
                      help="run length [s] (default 1.2 x the half-cycle estimate of the settling time + 5 periods)")  # fmt: skip
    simu.add_argument("--sensor", choices=("tip_velocity", "tip_slope_rate"), default=None,
                      help="signal of the sign law (default: tip velocity for mode 1, w_xt(L) for higher modes,"
                           " as in the experiment; w_xt(L) is eq 2.7's printed signal)")  # fmt: skip
    _add_output(simu)
    simu.set_defaults(run=cmd_simulate)
    _add_study_parser(sub)
    _add_treatment_parser(sub)

    mat = sub.add_parser(
        "material",
        help="core materials: fit an internal-variable (GHM, ADF, Prony) law for time-domain models",
        description="Work on a core material (a bundled name or a material TOML file).",
    )
    mat_sub = mat.add_subparsers(dest="material_command", required=True, metavar="ACTION")
    fit = mat_sub.add_parser(
        "fit",
        help="fit a GHM, ADF or Prony law to a table or fractional law over a band",
        description="Fit an internal-variable law (docs/materials.md, section 8) to MATERIAL over --band F1:F2 [Hz]:"
        " bounded least squares on log storage modulus and loss factor, every coefficient > 0 (passive and causal);"
        " prints the coefficients, the optimiser's verdict with the residual, and the error per decade. A fit that"
        " does not converge exits 3 (the report still printed, marked FAILED).",
    )
    fit.add_argument("material", metavar="MATERIAL", help="bundled material name or material TOML file")
    fit.add_argument("--model", choices=("ghm", "adf", "prony"), default="adf",
                     help="law to fit (default adf: it converges on the bundled materials; a fit that does not"
                          " converge exits 3)")  # fmt: skip
    fit.add_argument("--terms", type=_int_up_to(20, "more terms only add unidentifiable relaxations"), default=4,
                     metavar="N", help="terms (mini-oscillators, fields or branches; default 4)")  # fmt: skip
    fit.add_argument("--band", type=_band, required=True, metavar="F1:F2",
                     help="frequency band [Hz], 0 < F1 < F2, e.g. 10:10000")  # fmt: skip
    fit.add_argument("--plot", default=None, metavar="FILE",
                     help="write a storage modulus / loss factor plot (PNG) to FILE (must not exist)")  # fmt: skip
    _add_output(fit)
    fit.set_defaults(run=cmd_material)
    # "--band -10:100" is a (bad) value, not an option: let _band state the rule for it
    import re

    fit._negative_number_matcher = re.compile(r"^-(?:\d|\.\d)")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage errors (2), --help and --version (0)
        return int(exc.code or 0)
    outcome = None
    try:
        _check_output(args.output)
        outcome = args.run(args)
        from .control.export import json_safe

        result = json_safe(outcome.result)
        if args.output:
            with open(args.output, "x", encoding="utf-8") as f:  # "x": never overwrite
                f.write(json.dumps(result, indent=2) + "\n")
        print(json.dumps(result, indent=2) if args.json else outcome.text, flush=True)
    except BrokenPipeError:  # stdout closed early (| head): not an error of the run
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_FAILED if outcome is not None and outcome.failure else EXIT_OK
    except (ProblemError, ValueError, ArithmeticError, OSError, MemoryError) as exc:
        print(f"acld-opt: error: {_one_line(exc) or type(exc).__name__}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("acld-opt: error: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 -- a bug, not the user's input: still one line, with its type to report
        print(f"acld-opt: error: internal error ({type(exc).__name__}: {_one_line(exc)[:300]}); please report it",
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERNAL
    if outcome.failure:
        print(f"acld-opt: error: {_one_line(outcome.failure)}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
