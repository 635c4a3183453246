"""The README's Python examples are tests: each block runs verbatim, and OMPL must print no Error: or Warning: line.

The guide's pages (``docs/*.md``) are held to the same rule: each page's
blocks run in order in one child interpreter of their own, so a page's
examples stand alone (they may use names of earlier blocks of the same page,
never of another page).

OMPL logs from C++ straight to the process's file descriptors (``Info:`` to
stdout, ``Warning:`` and ``Error:`` to stderr), which pytest's capture of
``sys.stdout`` does not see; so the blocks run in a child process whose
output is read whole. The blocks run in order in one interpreter, as a
reader pastes them one after the other (later blocks use the names of
earlier ones).

Time limits: ``CBF_OMPL_EXAMPLE_TIME_LIMIT`` (seconds, default 1 here; ``0``
for none) caps every ``SimpleSetup.solve(t)`` and every Benchmark request's
``maxTime`` that the examples ask for. The cap is applied by the child
process before the blocks run, so the blocks themselves stay verbatim.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
# Every guide page with at least one ```python block; a page without one has nothing to run.
DOC_PAGES = sorted(p for p in (ROOT / "docs").glob("*.md") if "```python" in p.read_text(encoding="utf-8"))
TIME_LIMIT_VAR = "CBF_OMPL_EXAMPLE_TIME_LIMIT"
# OMPL's console format: "Error:   <message>", "Warning: <message>" at the start of a line.
OMPL_PROBLEM = re.compile(r"^(Error|Warning):", re.MULTILINE)
_BLOCK = re.compile(r"^```python\n(.*?)^```", re.MULTILINE | re.DOTALL)
_MARK = "@@cbf-ompl-readme-block"

# Runs before the blocks: the time cap, then each block with a marker on both streams.
_RUNNER = '''
import os, sys
cap = float(os.environ.get("{var}", "0") or 0)
if cap > 0:
    from ompl import control as oc, geometric as og, tools as ot

    def capped(solve):
        def solve_capped(self, *args):
            if args and isinstance(args[0], (int, float)):
                args = (min(float(args[0]), cap),) + args[1:]
            return solve(self, *args)
        return solve_capped

    og.SimpleSetup.solve = capped(og.SimpleSetup.solve)
    oc.SimpleSetup.solve = capped(oc.SimpleSetup.solve)
    benchmark = ot.Benchmark.benchmark

    def benchmark_capped(self, request):
        request.maxTime = min(request.maxTime, cap)
        return benchmark(self, request)

    ot.Benchmark.benchmark = benchmark_capped
namespace = {{"__name__": "__main__"}}
for i, path in enumerate(sys.argv[1:]):
    for fd in (1, 2):
        os.write(fd, ("{mark} %d\\n" % i).encode())
    code = compile(open(path, encoding="utf-8").read(), "python block %d" % (i + 1), "exec")
    exec(code, namespace)
    sys.stdout.flush()
    sys.stderr.flush()
'''


def readme_blocks(text: str) -> list[str]:
    """The ```python blocks of a Markdown text, in order."""
    return _BLOCK.findall(text)


def run_blocks(blocks: list[str], cwd: Path, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    """Run ``blocks`` in order in one child interpreter; stdout and stderr are captured whole."""
    paths = []
    for i, block in enumerate(blocks):
        path = cwd / f"block{i}.py"
        path.write_text(block, encoding="utf-8")
        paths.append(str(path))
    runner = cwd / "run_blocks.py"
    runner.write_text(_RUNNER.format(var=TIME_LIMIT_VAR, mark=_MARK), encoding="utf-8")
    env = dict(os.environ)
    env.setdefault(TIME_LIMIT_VAR, "1")
    return subprocess.run(
        [sys.executable, str(runner), *paths], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


def ompl_problems(output: str) -> list[str]:
    """OMPL ``Error:``/``Warning:`` lines of ``output``, each with the block it came from."""
    block = "before the first block"
    found = []
    for line in output.splitlines():
        if line.startswith(_MARK):
            block = f"block {int(line.split()[-1]) + 1}"
        elif OMPL_PROBLEM.match(line):
            found.append(f"{block}: {line}")
    return found


def test_readme_has_python_examples() -> None:
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    assert len(blocks) >= 2
    assert "make_geometric_setup" in blocks[0]


def test_readme_python_blocks_run_cleanly(tmp_path: Path) -> None:
    blocks = readme_blocks(README.read_text(encoding="utf-8"))
    proc = run_blocks(blocks, tmp_path)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, output[-4000:]
    assert proc.stdout.count(_MARK) == len(blocks), "not every block ran"
    assert ompl_problems(output) == [], output[-4000:]


def test_the_guide_pages_have_python_examples() -> None:
    """The pages whose examples moved out of the README are found (a broken glob would test nothing)."""
    names = {p.name for p in DOC_PAGES}
    assert {"benchmarks.md", "paper.md", "planners.md", "robots.md", "safety.md", "scenes.md"} <= names, names


@pytest.mark.parametrize("page", DOC_PAGES, ids=[p.name for p in DOC_PAGES])
def test_guide_page_python_blocks_run_cleanly(page: Path, tmp_path: Path) -> None:
    blocks = readme_blocks(page.read_text(encoding="utf-8"))
    proc = run_blocks(blocks, tmp_path)
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, f"{page.name}: " + output[-4000:]
    assert proc.stdout.count(_MARK) == len(blocks), f"{page.name}: not every block ran"
    assert ompl_problems(output) == [], f"{page.name}: " + output[-4000:]


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        # The quick start's old order: seeding after OMPL objects exist prints an Error line.
        (
            "import cbf_ompl\nfrom ompl import util as ou\n"
            "ss = cbf_ompl.make_geometric_setup(cbf_ompl.load_scene('empty'), cbf_ompl.make_robot('unicycle'))\n"
            "ou.RNG.setSeed(1)\n",
            "Random number generation already started",
        ),
        ("from ompl import util as ou\nou.OMPL_WARN('careful')\n", "Warning: careful"),
    ],
)
def test_the_check_sees_ompls_own_messages(code: str, expected: str, tmp_path: Path) -> None:
    proc = run_blocks([code], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    problems = ompl_problems(proc.stdout + proc.stderr)
    assert len(problems) == 1 and problems[0].startswith("block 1: ") and expected in problems[0], problems


@pytest.mark.parametrize(("cap", "wrapped"), [("1", True), ("0", False)])
def test_the_time_cap_wraps_solve_and_benchmark(cap: str, wrapped: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(TIME_LIMIT_VAR, cap)
    code = (
        "from ompl import control as oc, geometric as og, tools as ot\n"
        "print('WRAPPED', [f.__name__.endswith('_capped') for f in "
        "(og.SimpleSetup.solve, oc.SimpleSetup.solve, ot.Benchmark.benchmark)])\n"
    )
    proc = run_blocks([code], tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"WRAPPED {[wrapped] * 3}" in proc.stdout
