"""Issue 18: refusals and results of the material, reproduce and simulate commands and of the
problem reader, one test (or a few) per finding. A refusal is one stderr line
``acld-opt: error: ...`` naming the key or option (README, "Conventions"); the commands run
in-process through ``main([...])``, kept short.
"""

import copy
import json
import math
import re
import tomllib
import warnings
from pathlib import Path

import pytest

from acld_opt.cli import main
from acld_opt.problem import ProblemError, problem_from_dict
from acld_opt.problem import materials as mt
from acld_opt.problem import reader as rd
from tests.test_cli_refusals import call, refused

ROOT = Path(__file__).resolve().parent.parent
PROBLEMS = ROOT / "problems"
STEEL = str(PROBLEMS / "plump_steel.toml")
THESIS_TEXT = (PROBLEMS / "thesis_table1.toml").read_text(encoding="utf-8")
THESIS = tomllib.loads(THESIS_TEXT)
DELTANE = {"model": "fractional-zener", "relaxed": "1.4 MPa", "unrelaxed": "0.54 GPa", "relaxation_time": "0.52 us",
           "order": 0.59}  # fmt: skip
#: An illustrative WLF shift (the universal constants for Ts ~ Tg + 50 K), referred to 20 degC: its pole is at -81.6 degC.
WLF = {"law": "wlf", "C1": 8.86, "C2": "101.6 K", "reference_temperature": "20 degC"}


def thesis_with_core(**core):
    data = copy.deepcopy(THESIS)
    data["core"] = {"thickness": "0.25 mm", **core}
    return data


# --------------------------------------------------------------------------
# 1. WLF near its pole (and any shift law beyond floating point): refused at read time, naming the key
# --------------------------------------------------------------------------
def test_wlf_near_its_pole_is_refused_at_read_time_naming_the_temperature():
    # T = -80 degC: C2 + T - Tref = 1.6 K > 0 (the rule of docs/materials.md allows it), but
    # log10 a_T = 8.86 * 100 / 1.6 = 553.75 is beyond floating point: was a raw OverflowError
    data = thesis_with_core(density="1460 kg/m^3", modulus={**DELTANE, "shift": WLF}, temperature="-80 degC")
    with pytest.raises(ProblemError) as err:
        problem_from_dict(data)
    text = str(err.value)
    assert text.startswith("[core] temperature:") and "pole" in text and "-81.6 degC" in text, text
    # just inside the accepted shift (100 decades: about -73.3 degC here) it reads
    data["core"]["temperature"] = "-73 degC"
    assert problem_from_dict(data).core.temperature == pytest.approx(200.15)


def test_arrhenius_beyond_floating_point_is_refused_naming_the_temperature():
    shift = {"law": "arrhenius", "activation_energy": "1000 kJ/mol", "reference_temperature": "300 K"}
    data = thesis_with_core(density="1460 kg/m^3", modulus={**DELTANE, "shift": shift}, temperature="10 K")
    with pytest.raises(ProblemError, match=r"^\[core\] temperature: .*Arrhenius"):
        problem_from_dict(data)


def test_cli_refuses_a_temperature_near_the_wlf_pole(capsys, tmp_path):
    (tmp_path / "rubber.toml").write_text(
        '[material]\nname = "rubber"\nsource = "test: Deltane law, illustrative WLF"\ndensity = "1460 kg/m^3"\n'
        '[modulus]\nmodel = "fractional-zener"\nrelaxed = "1.4 MPa"\nunrelaxed = "0.54 GPa"\n'
        'relaxation_time = "0.52 us"\norder = 0.59\n[modulus.shift]\nlaw = "wlf"\nC1 = 8.86\nC2 = "101.6 K"\n'
        'reference_temperature = "20 degC"\n', encoding="utf-8")  # fmt: skip
    text = THESIS_TEXT.replace('shear_modulus = "0.35 MPa"', 'material = "rubber.toml"\ntemperature = "-80 degC"')
    text = re.sub(r"\nloss_factor = 1\.5[^\n]*", "", text, count=1)
    (tmp_path / "cold.toml").write_text(text, encoding="utf-8")
    _, line = refused(capsys, 1, "modes", tmp_path / "cold.toml", names=("[core] temperature", "pole"))
    assert "Numerical result out of range" not in line


# --------------------------------------------------------------------------
# 2. reproduce thesis-table2 on a [[patch]] problem: refused as other problems are (was exit 4)
# --------------------------------------------------------------------------
def test_reproduce_refuses_a_patch_problem(capsys):
    refused(capsys, 1, "reproduce", "thesis-table2", "--problem", "cantilever_two_patches", names="[[patch]]")
    refused(capsys, 1, "reproduce", "thesis-table2", "--problem", STEEL, names="[constraining_layer]")


# --------------------------------------------------------------------------
# 3. material fit: its argument and options named, the band's rule stated, a fit that does not converge fails
# --------------------------------------------------------------------------
def test_material_fit_names_its_material_argument(capsys, tmp_path):
    _, line = refused(capsys, 1, "material", "fit", "no-such-rubber", "--band", "10:100", names="MATERIAL")
    assert "[core]" not in line
    (tmp_path / "nosource.toml").write_text('[material]\nname = "x"\n[modulus]\nmodel = "constant"\n'
                                            'storage = "1 MPa"\nloss_factor = 0.5\n', encoding="utf-8")  # fmt: skip
    _, line = refused(capsys, 1, "material", "fit", tmp_path / "nosource.toml", "--band", "10:100",
                      names=("MATERIAL", "source"))  # fmt: skip
    assert "[core]" not in line
    # the problem reader names the section whose material it reads
    data = copy.deepcopy(THESIS)
    del data["core"], data["constraining_layer"]
    data["free_layer"] = {"thickness": "1 mm", "material": "no-such-rubber", "poisson_ratio": 0.45}
    with pytest.raises(ProblemError, match=r"^\[free_layer\] material: "):
        problem_from_dict(data)


@pytest.mark.parametrize("command", [("material", "fit", "deltane-350", "--band", "10:1000"),
                                     ("frf", "--from", "10", "--to", "100")])  # fmt: skip
def test_plot_errors_name_plot(capsys, tmp_path, command):
    (tmp_path / "exists.png").write_bytes(b"")
    for plot in (tmp_path / "exists.png", tmp_path / "no-such-dir" / "fit.png"):
        _, line = refused(capsys, 1, *command, "--plot", plot, names="--plot")
        assert "--output" not in line
    assert (tmp_path / "exists.png").read_bytes() == b""


@pytest.mark.parametrize("band", ["-10:100", "=-10:100", "0:100", "100:10", "10", "10:inf", "a:b"])
def test_material_fit_band_states_the_rule(capsys, band):
    args = ["material", "fit", "deltane-350", f"--band{band}" if band.startswith("=") else "--band"]
    args += [] if band.startswith("=") else [band]
    _, line = refused(capsys, 2, *args, names=("--band", "0 < F1 < F2", "Hz"))
    assert "expected one argument" not in line


def test_a_fit_that_does_not_converge_exits_3_with_the_reason(capsys):
    # GHM on deltane-350 (4 terms, 10 Hz..10 kHz): the terms drift towards overdamped ones and the
    # optimiser stops at its evaluation limit; that was printed as text with exit 0
    code, out, err = call(capsys, "material", "fit", "deltane-350", "--model", "ghm", "--band", "10:10000", "--json")
    errors = [line for line in err.strip().splitlines() if line.startswith("acld-opt: error: ")]
    assert code == 3, err
    assert len(errors) == 1 and "did not converge" in errors[0] and "maximum number of function evaluations" in errors[0]
    result = json.loads(out)  # the full result is still printed
    assert result["success"] is False and result["model"] == "ghm"


@pytest.mark.parametrize("name,band", [("deltane-350", "10:10000"), ("sdll151-elastomer", "1:1500"),
                                       ("illustrative-deltane-wlf", "10:10000")])  # fmt: skip
def test_the_default_fit_converges_on_the_bundled_materials(capsys, name, band):
    """The documented criterion (docs/materials.md 8.1, material_fit module docstring): the optimiser
    stops on a tolerance (ftol, xtol or gtol; status > 0), with its residual stated."""
    code, out, err = call(capsys, "material", "fit", name, "--band", band)
    assert code == 0, err
    assert "optimiser: converged" in out and re.search(r"residual \(half the sum of squares\) \d", out), out
    code, out, err = call(capsys, "material", "fit", name, "--band", band, "--json")
    result = json.loads(out)
    assert code == 0 and result["model"] == "adf" and result["success"] is True
    assert re.match(r"`(ftol|xtol|gtol)` termination condition is satisfied", result["message"]), result["message"]
    assert math.isfinite(result["cost"]) and result["storage_error"] < 0.2  # deltane 0.059, sdll151 0.12


# --------------------------------------------------------------------------
# 4. simulate: a release beyond the linear theory refused; --continuous and --sample-rate exclusive
# --------------------------------------------------------------------------
def test_simulate_refuses_a_release_beyond_the_linear_theory(capsys):
    from acld_opt.analysis import validity

    _, line = refused(capsys, 1, "simulate", STEEL, "--vc", "500", "--tip-deflection", "10", "--t-end", "0.05",
                      names=("--tip-deflection", "linear theory"))  # fmt: skip
    assert "0.0292 m" in line  # 0.2 x 0.146 m
    # the seed's own releases are inside it (aluminium: 0.167 m on 1.22 m, 0.137 L; steel 0.02 m on 0.146 m)
    assert validity.REFUSE_FACTOR * validity.FRACTION == 0.2 and 0.167 / 1.22 < 0.2 and 0.02 / 0.146 < 0.2
    code, out, err = call(capsys, "simulate", STEEL, "--vc", "500", "--tip-deflection", "0.029", "--t-end", "0.05")
    assert code == 0, err
    code, out, _ = call(capsys, "simulate", "--help")
    assert "0.2 L" in " ".join(out.split())


def test_simulate_continuous_and_sample_rate_are_mutually_exclusive(capsys):
    _, line = refused(capsys, 2, "simulate", STEEL, "--vc", "500", "--continuous", "--sample-rate", "1000",
                      "--t-end", "0.05", names=("--sample-rate", "--continuous"))  # fmt: skip
    code, out, _ = call(capsys, "simulate", "--help")
    assert "[--sample-rate HZ | --continuous]" in " ".join(out.split())
    code, out, err = call(capsys, "simulate", STEEL, "--vc", "500", "--t-end", "0.05", "--json")
    assert code == 0 and json.loads(out)["sample_rate_hz"] == 1000.0, err  # the default rate is unchanged


# --------------------------------------------------------------------------
# 5. a [free_layer] with a Young's-modulus law needs no poisson_ratio (its physics uses E itself)
# --------------------------------------------------------------------------
def _free_layer_beam(**modulus):
    law = {"model": "table", "quantity": "young", "frequency": ["10 Hz", "1000 Hz"],
           "storage": ["50 MPa", "400 MPa"], "loss_factor": [0.8, 0.4], **modulus}  # fmt: skip
    return {"problem": {"name": "free layer"}, "beam": {"length": "0.1 m", "width": "0.025 m"},
            "base": {"thickness": "1.25 mm", "youngs_modulus": "206.85 GPa", "density": "8000 kg/m^3"},
            "free_layer": {"thickness": "1.25 mm", "density": "1200 kg/m^3", "modulus": law}}  # fmt: skip


def test_a_free_layer_takes_a_youngs_law_without_poisson_ratio():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the nominal frequency may lie outside the table
        p = problem_from_dict(_free_layer_beam())
        q = problem_from_dict(_free_layer_beam(poisson_ratio=0.45))
    assert p.free_layer.material.poisson_ratio is None
    assert p.free_layer.youngs_modulus == q.free_layer.youngs_modulus
    assert p.free_layer.loss_factor == q.free_layer.loss_factor
    # a core does need nu (G = E / (2 (1 + nu))): still refused, naming the key
    law = _free_layer_beam()["free_layer"]["modulus"]
    with pytest.raises(ProblemError, match=r"^\[core\.modulus\] poisson_ratio: "):
        problem_from_dict(thesis_with_core(density="1000 kg/m^3", modulus=law))


# --------------------------------------------------------------------------
# 6. text output never prints a negative zero
# --------------------------------------------------------------------------
def test_modes_text_never_prints_a_negative_zero(capsys):
    code, out, err = call(capsys, "modes", STEEL)  # a bare beam: loss factors of +-1e-17
    assert code == 0, err
    negative_zeros = [t for t in re.findall(r"(?<![\w.])-\d*\.?\d+(?:[eE][+-]?\d+)?", out) if float(t) == 0.0]
    assert not negative_zeros, out


# --------------------------------------------------------------------------
# 7. a bundled material with a temperature shift law, honestly labelled; deltane-350 says why it has none
# --------------------------------------------------------------------------
def test_a_bundled_material_has_a_shift_law_labelled_illustrative():
    shifted = [n for n in mt.bundled_materials() if rd.load_material(n).shift is not None]
    assert shifted == ["illustrative-deltane-wlf"]
    m = rd.load_material("illustrative-deltane-wlf")
    said = f"{m.description} {m.source}"
    assert "ILLUSTRATIVE" in m.description and "NOT measured" in m.source
    assert all(s in said for s in ("Williams", "Landel", "Ferry", "1955", "C1 = 8.86", "C2 = 101.6 K"))
    assert (m.shift.C1, m.shift.C2, m.shift.reference_temperature) == (8.86, 101.6, 293.15)
    deltane = rd.load_material("deltane-350")
    assert m.law == deltane.law and m.density == deltane.density and deltane.shift is None
    text = (ROOT / "materials" / "deltane-350.toml").read_text(encoding="utf-8")
    assert "No temperature shift law" in text and "illustrative-deltane-wlf" in text
    # usable at a temperature, with the shift by the formula
    p = problem_from_dict(thesis_with_core(material="illustrative-deltane-wlf", temperature="40 degC"))
    assert p.core.material.shift_factor(p.core.temperature) == pytest.approx(10 ** (-8.86 * 20 / 121.6), rel=1e-13)
    with pytest.raises(ProblemError, match=r"^\[core\] temperature: material 'deltane-350' has no shift law"):
        problem_from_dict(thesis_with_core(material="deltane-350", temperature="40 degC"))
