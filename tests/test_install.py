"""A non-editable install runs the main job from any directory.

The wheel is built from this checkout and unpacked into a temporary directory that is put first on
``sys.path`` of a child interpreter (the test environment's own, which has the dependencies); the
child runs in another temporary directory, so nothing of the source checkout is reachable by a
relative path. A bundled problem resolved as a path beside the package (once
``site-packages/problems/thesis_table1.toml``) exists only in a checkout and fails here.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(site directory holding the installed wheel, a working directory outside the checkout)."""
    wheels = tmp_path_factory.mktemp("wheel")
    site = tmp_path_factory.mktemp("site")
    pip = [sys.executable, "-m", "pip", "-q", "--disable-pip-version-check"]
    built = subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(ROOT)],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    if built.returncode != 0:  # this venv's setuptools is older than pyproject's build requirement
        built = subprocess.run([*pip, "wheel", "--no-deps", "-w", str(wheels), str(ROOT)],
                               capture_output=True, text=True, timeout=300)  # fmt: skip
    assert built.returncode == 0, built.stderr[-2000:]
    (wheel,) = wheels.glob("acld_opt-*.whl")
    unpacked = subprocess.run([*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)],
                              capture_output=True, text=True, timeout=300)  # fmt: skip
    assert unpacked.returncode == 0, unpacked.stderr[-2000:]
    return site, tmp_path_factory.mktemp("elsewhere")


def run_installed(installed, *args):
    site, cwd = installed
    env = {**os.environ, "PYTHONPATH": str(site), "PYTHONNOUSERSITE": "1"}
    code = "import sys, acld_opt, acld_opt.cli as c; print(acld_opt.__file__, file=sys.stderr); sys.exit(c.main())"
    return subprocess.run([sys.executable, "-c", code, *args], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=600)  # fmt: skip


def test_wheel_runs_the_default_design_outside_the_checkout(installed):
    done = run_installed(installed, "design", "--json", "--quiet")
    site = installed[0]
    assert str(site) in done.stderr.splitlines()[0], "the child imported the checkout, not the wheel"
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    assert result["success"] is True
    # The default problem is the bundled Table 1 beam: the thesis scheme's comparison is made for it
    # alone, so its presence shows the default was recognised as that problem.
    assert "thesis" in json.dumps(result).lower()


@pytest.mark.parametrize("command", [("reproduce", "thesis-table2", "--json"), ("modes", "--json"),
                                     ("simulate", "--vc", "500", "--json")])  # fmt: skip
def test_wheel_runs_every_default_problem(installed, command):
    done = run_installed(installed, *command)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout)
