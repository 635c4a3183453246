"""The sanitizer driver (``tests/native/core_driver.py``) on the installed core, small (issue 22).

``tools/sanitize_core.sh`` runs the driver with the core built under
AddressSanitizer and UBSan (CI runs it after the suite); here it runs on the
normal build with one random scene per robot and the ``office`` map scene,
so that the driver's own checks (native loop used, every tree edge and the
path verified, OMPL's ``check()``) are exercised with every change.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_driver_plans_random_scenes_for_every_robot() -> None:
    out = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "native" / "core_driver.py"), "--scenes", "1", "--iterations", "60"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    last = out.stdout.strip().splitlines()[-1]
    # 2-D: 3 robots x (1 + office); 3-D: 3 robots x 1; moving: 2 scenes x 3 robots
    assert last.startswith("ok 15 runs"), out.stdout
