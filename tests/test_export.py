"""acld-opt export: discretisation, the sampled-data recheck on the full model, and the written
controller (JSON, python-control, C compiled with the system compiler and driven through ctypes)."""

import ctypes
import importlib.util
import json
import shutil
import subprocess

import numpy as np
import pytest

from acld_opt.cli import main
from acld_opt.control.compensators import Controller
from acld_opt.control.export import DesignFileError, _c_files, discretise, load_design

CC = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("design") / "design.json"
    assert main(["design", "--quiet", "--output", str(path)]) == 0
    return path


def _ppf_controller():
    """A 4th-order dynamic compensator (two PPF filters, the shape ``--law ppf`` designs)."""
    blocks, B, C = [], [], []
    for w, z, g in ((1120.0, 0.39, 3.16), (16130.0, 0.73, -10.3)):
        blocks.append(w * np.array([[0.0, 1.0], [-1.0, -2 * z]]))
        B += [0.0, w]
        C += [-g, 0.0]
    A = np.block([[blocks[0], np.zeros((2, 2))], [np.zeros((2, 2)), blocks[1]]])
    return Controller(A, np.array(B)[:, None], np.array(C)[None, :], np.zeros((1, 1)), ("sensor_displacement",),
                      "strain", "ppf")  # fmt: skip


def _compile(tmp_path, files):
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    lib = tmp_path / "libacld.so"
    sources = [str(tmp_path / "acld_controller.c"), str(tmp_path / "acld_ctrl_casadi.c")]
    proc = subprocess.run([CC, "-std=c99", "-O2", "-Wall", "-Werror=implicit-function-declaration", "-shared",
                           "-fPIC", "-o", str(lib), *sources, "-lm"], check=False, capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    dll = ctypes.CDLL(str(lib))
    dll.acld_step.restype = ctypes.c_double
    dll.acld_step.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    return dll


def _python_steps(ctrl, ys):
    x, out = np.zeros(ctrl.order), []
    for y in ys:
        out.append(float((ctrl.C @ x + ctrl.D @ y)[0]))
        x = ctrl.A @ x + ctrl.B @ y
    return np.array(out)


@pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on this machine")
@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_generated_c_matches_the_python_controller(tmp_path, method):
    disc = discretise(_ppf_controller(), 1 / 20000.0, method)
    dll = _compile(tmp_path, _c_files(disc, "test"))
    rng = np.random.default_rng(1)
    ys = rng.normal(scale=1e-3, size=(1000, 1))
    ref = _python_steps(disc, ys)
    state = (ctypes.c_double * disc.order)()
    got = np.array([dll.acld_step(state, (ctypes.c_double * 1)(*y)) for y in ys])
    err = np.abs(got - ref).max() / np.abs(ref).max()
    print(f"C vs python, {method}: max relative difference {err:.1e} over 1000 steps")
    assert err < 1e-12  # achieved 1.8e-16 (tustin), 9e-17 (zoh): round-off


def test_refuses_a_file_that_is_not_a_design(tmp_path, capsys):
    other = tmp_path / "modes.json"
    other.write_text(json.dumps({"frequencies_hz": [1.0]}))
    with pytest.raises(DesignFileError, match="modes.json: not a design file"):
        load_design(other)
    (tmp_path / "junk.json").write_text("not json")
    assert main(["export", str(tmp_path / "junk.json"), "--sample-rate", "1e5", "--output", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert "junk.json: not a design file" in err and len(err.strip().splitlines()) == 1


def test_a_sample_rate_below_nyquist_is_refused_in_one_line(design_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["export", str(design_file), "--sample-rate", "3000", "--output", str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "twice the highest kept mode" in err and "--allow-aliasing" in err
    assert not out.exists()


def test_export_writes_every_format_and_the_check(design_file, tmp_path, capsys):
    out = tmp_path / "ctrl"
    code = main(["export", str(design_file), "--sample-rate", "100000", "--format", "json", "--format", "python",
                 "--format", "c", "--output", str(out), "--json", "--quiet"])  # fmt: skip
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    check = result["sampled_check"]
    assert check["stable"] and check["spectral_radius"] < 1
    # A static gain is unchanged by the sampling: D = -K of the design file (eps = -K y), to round-off.
    # K itself is an optimiser's answer, known only to its stopping tolerance (README: -31.1619).
    K = json.loads(design_file.read_text())["gains"]["sensor_displacement"]
    assert K == pytest.approx(-31.1619, abs=5e-5)
    assert result["controller"]["D"] == [[pytest.approx(-K, rel=1e-15)]]
    # 100 kHz and one sample of delay: within a few % of the continuous loop on the full model.
    assert abs(check["sampled_vs_continuous_relative"]) < 0.1
    assert check["decay_rate"] == pytest.approx(check["continuous_decay_rate"], rel=0.1)
    spec = importlib.util.spec_from_file_location("exported_controller", out / "controller.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    sys_d = mod.controller()
    assert sys_d.dt == pytest.approx(1e-5) and float(np.asarray(sys_d.D)[0, 0]) == pytest.approx(-K, rel=1e-15)
    saved = json.loads((out / "controller.json").read_text())
    assert saved["controller"]["dt"] == pytest.approx(1e-5)
    # Refuses to overwrite.
    assert main(["export", str(design_file), "--sample-rate", "100000", "--output", str(out), "--quiet"]) == 1
    if CC is not None:
        dll = _compile(tmp_path, {n: (out / n).read_text() for n in ("acld_controller.c", "acld_controller.h",
                                                                   "acld_ctrl_casadi.c", "acld_ctrl_casadi.h")})  # fmt: skip
        assert dll.acld_step(None, (ctypes.c_double * 1)(1e-3)) == pytest.approx(-K * 1e-3, rel=1e-15)


def test_sampled_h2_agrees_with_the_simulator():
    """The exact between-sample h2 (delay 0) against the simulator's sampled-data path on the
    design model (Simpson quadrature of its samples), and the design model's loop through the
    same code at 100 kHz."""
    from scipy.integrate import simpson

    from acld_opt import load_problem
    from acld_opt import simulate as sim
    from acld_opt.control.export import sampled_h2, sampled_loop
    from acld_opt.control.objectives import DesignSettings, _weight, design_plant
    from acld_opt.control.report import simulation_plant

    st = DesignSettings()
    plant = design_plant(load_problem("thesis_table1"), st)

    class Reduced:  # the design model with the state space's interface
        A, B = plant.reduced.A, plant.reduced.B

        def output(self, name):
            C, D = plant.reduced.output(name)
            return C, np.atleast_1d(D), 0 * np.atleast_1d(D)

    K, rate, r = -31.16194623985005, 1e5, _weight(plant, st)
    disc = discretise(Controller.static([K], ("sensor_displacement",), "strain"), 1 / rate)
    value = sampled_h2(*sampled_loop(Reduced(), disc, plant.load_amplitude, delay=0), r)
    T = 1 / rate
    run = sim.simulate(simulation_plant(plant), [sim.proportional("sensor_displacement", K, "strain")],
                       sim.impulse(plant.load_input, plant.load_amplitude), t_end=15000 * T, dt=T, sample_rate=rate)  # fmt: skip
    quad = simpson(run.outputs["sensor_displacement"] ** 2 + r * run.input("strain") ** 2, x=run.t)
    print(f"sampled h2 {value:.10g} vs simulator {quad:.10g}: {abs(value - quad) / quad:.1e}")
    assert value == pytest.approx(quad, rel=2e-5)  # achieved 4.6e-6 (Simpson on the samples)


@pytest.mark.skipif(CC is None, reason="no C compiler (cc, gcc or clang) on this machine")
def test_ppf_design_exports_to_c_matching_its_python_controller(tmp_path, capsys):
    """End to end: design --law ppf, export --format c --format python at 100 kHz (Tustin); the
    compiled acld_step against the exported controller.py's step over 1,000 samples."""
    design = tmp_path / "ppf.json"
    assert main(["design", "--law", "ppf", "--quiet", "--output", str(design)]) == 0
    out = tmp_path / "ctrl"
    assert main(["export", str(design), "--sample-rate", "100000", "--format", "c", "--format", "python", "--output",
                 str(out), "--json", "--quiet"]) == 0  # fmt: skip
    capsys.readouterr()
    spec = importlib.util.spec_from_file_location("exported_ppf", out / "controller.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.controller().dt == pytest.approx(1e-5) and mod.A.shape == (2, 2)
    dll = _compile(tmp_path, {n: (out / n).read_text() for n in ("acld_controller.c", "acld_controller.h",
                                                               "acld_ctrl_casadi.c", "acld_ctrl_casadi.h")})  # fmt: skip
    ys = np.random.default_rng(2).normal(scale=1e-3, size=(1000, 1))
    x = np.zeros(2)
    ref = np.array([mod.step(x, y) for y in ys])
    state = (ctypes.c_double * 2)()
    got = np.array([dll.acld_step(state, (ctypes.c_double * 1)(*y)) for y in ys])
    err = np.abs(got - ref).max() / np.abs(ref).max()
    print(f"ppf C vs controller.py: {err:.1e}")
    assert err < 1e-12  # achieved 1.5e-15 (summation order)
    assert np.allclose(np.array(state[:]), x, rtol=1e-12, atol=0)
