"""The culling grid of the native core, in 2-D and 3-D, against the linear scan (C++ driver).

``tests/native/shape_grid_fuzz.cpp`` builds random scenes of ellipses /
ellipsoids and half-planes directly on ``cbf::Scene<D, ...>`` (the Python
bindings are 2-D only) and compares the kept set of every culling call
through the grid with the linear scan's, element for element. It is compiled
here with the core's floating-point flags; the sanitizer build is in its
header.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "tests" / "native" / "shape_grid_fuzz.cpp"


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ is not installed")
def test_grid_culling_equals_the_linear_scan_in_2d_and_3d(tmp_path: Path) -> None:
    exe = tmp_path / "shape_grid_fuzz"
    subprocess.run(
        ["g++", "-std=c++17", "-O2", "-ffp-contract=off", "-fno-fast-math", f"-I{ROOT / 'cbf_ompl/native/src'}",
         str(SOURCE), "-o", str(exe)],
        check=True,
        timeout=600,
    )
    out = subprocess.run([str(exe)], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    word, count = out.stdout.split()
    assert word == "ok" and int(count) == 2 * 40 * 60 * 12 * 2
