"""numba's cache is keyed by the source its kernels were compiled from (softtripod._numba_cache):
an edited kernel, or a file a kernel depends on, is always the code that runs."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import softtripod
from softtripod import _numba_cache as nc

PACKAGE = Path(softtripod.__file__).resolve().parent


@pytest.fixture
def package_copy(tmp_path):
    dest = tmp_path / "src" / "softtripod"
    shutil.copytree(PACKAGE, dest, ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def test_the_cache_directory_is_keyed_under_the_users_base(tmp_path):
    digest = nc.source_digest()
    assert nc.keyed_cache_dir({"NUMBA_CACHE_DIR": str(tmp_path)}) == \
        tmp_path / f"softtripod-src-{digest}"
    # inherited from a parent process (already keyed): the same base, no nesting
    inherited = tmp_path / "softtripod-src-0123456789abcdef"
    assert nc.keyed_cache_dir({"NUMBA_CACHE_DIR": str(inherited)}) == \
        tmp_path / f"softtripod-src-{digest}"
    default = nc.keyed_cache_dir({})
    assert default.parent.name == "numba" and default.parent.parent.name == "softtripod"
    # this process: set at import, before any kernel
    assert os.environ["NUMBA_CACHE_DIR"].endswith(f"softtripod-src-{digest}")


def test_kernel_sources_hold_the_kernels_and_what_they_import():
    names = {p.relative_to(PACKAGE).as_posix() for p in nc.kernel_sources()}
    # (10) in control/kernels.py inlines (9) from estimation/uncertainty.py and the
    # differentiator kernels: the cross-file dependencies numba's own check misses
    assert {"control/kernels.py", "estimation/uncertainty.py", "estimation/kernels.py",
            "estimation/eso.py", "fem/kernels.py", "fem/reduced_kernels.py",
            "model/angles.py"} <= names
    assert "cli/main.py" not in names and "hardware/robot_loop.py" not in names


def test_the_digest_changes_with_a_kernel_dependency_only(package_copy):
    before = nc.source_digest(package_copy)
    cli = package_copy / "cli" / "main.py"
    cli.write_text(cli.read_text() + "\n# an edit the kernels cannot see\n")
    assert nc.source_digest(package_copy) == before
    eq9 = package_copy / "estimation" / "uncertainty.py"
    eq9.write_text(eq9.read_text().replace("acc -= B[i, j] * u[j]", "acc += B[i, j] * u[j]"))
    assert nc.source_digest(package_copy) != before


_D_HAT = """
import json
import numpy as np
import softtripod as st
from softtripod.control.compensating import CompensatingController
model = st.synthetic_model()
c = CompensatingController(model, st.LevantDifferentiator(order=2, L=100.0, dt=0.01),
                           Kp=np.full(3, 4.0), Kd=np.full(3, 4.0), input_aware=False)
assert c.has_kernel and st.__file__.startswith(__import__("sys").argv[1])
c.reset(np.zeros(3), 0.0, np.zeros(3))
for k in range(1, 4):
    c.step(np.zeros(3), 0.01 * k, np.zeros((3, 3)), np.full(3, 0.1))
print(json.dumps({"d_hat": list(c.diagnostics()["d_hat"]), "B_u": list(model.B @ np.full(3, 0.1))}))
"""


@pytest.mark.slow
def test_an_edited_kernel_runs_on_a_warm_cache(package_copy, tmp_path):
    # At rest (estimates 0) the corrected (9) is d_hat = -B u. The compensating controller's
    # kernel (control/kernels.py) inlines (9) from estimation/uncertainty.py: flipping the sign
    # of B u there, with the cache warm from the unedited run, must flip d_hat.
    env = dict(os.environ, PYTHONPATH=str(package_copy.parent),
               NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def d_hat():
        out = subprocess.run([sys.executable, "-c", _D_HAT, str(package_copy)], env=env,
                             capture_output=True, text=True, timeout=240, check=True).stdout
        result = json.loads(out.strip().splitlines()[-1])
        return result["d_hat"], result["B_u"]

    d, B_u = d_hat()
    assert d == pytest.approx([-b for b in B_u], abs=1e-9)
    eq9 = package_copy / "estimation" / "uncertainty.py"
    eq9.write_text(eq9.read_text().replace("acc -= B[i, j] * u[j]", "acc += B[i, j] * u[j]"))
    d, B_u = d_hat()
    assert d == pytest.approx(B_u, abs=1e-9)
    assert len(list((tmp_path / "cache").glob("softtripod-src-*"))) == 2
