"""Open every Planner Arena page on a benchmark database in headless Chromium; fail on any error.

    python benchmarks/arena_check.py results/benchmark.db --out arena-shots

Starts Planner Arena 1.0.1 (its Shiny app ``plannerarena.app:app``, the app
the ``plannerarena`` command runs, here on a free port) with
``DATABASE=DB``, opens it in headless Chromium through selenium, and for
every problem of the database visits the Overall performance, Progress and
Regression pages with the ``best cost`` attribute selected, then both tabs
of Database info. Each view is saved as a PNG in ``--out``. The check fails
(exit 1) if any page shows a Shiny output error (the red "Error: ..." that
Planner Arena puts in place of a plot) or the app dies; notifications
(Regression's "Need data for more than 1 version of OMPL") are reported,
not failures.

Needs ``apt-get install -y chromium chromium-driver`` and
``pip install 'cbf-ompl[arena]'`` (selenium). Not part of the test suite:
``tests/test_arena.py`` runs the pages' queries without a browser.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

PAGES = ("performance", "progress", "regression")
ATTRIBUTE = "best cost"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1600,1300",
)


def free_port() -> int:
    """A TCP port that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_arena(db: Path, port: int, log_path: Path) -> subprocess.Popen[bytes]:
    """Start Planner Arena on ``db`` and wait until it answers HTTP."""
    env = dict(os.environ, DATABASE=str(db.resolve()))
    cmd = [sys.executable, "-m", "shiny", "run", "--host", "127.0.0.1", "--port", str(port), "plannerarena.app:app"]
    log = log_path.open("wb")
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"plannerarena exited with {proc.returncode}; see {log_path}")
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as r:
                if r.status == 200:
                    return proc
        except OSError:
            time.sleep(0.5)
    proc.kill()
    raise RuntimeError(f"plannerarena did not answer on port {port} within 60 s; see {log_path}")


def make_driver(profile: str) -> Any:
    """Headless Chromium with a fresh, empty profile."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for flag in CHROMIUM_FLAGS:
        opts.add_argument(flag)
    opts.add_argument(f"--user-data-dir={profile}")
    if Path("/usr/bin/chromium").exists():
        opts.binary_location = "/usr/bin/chromium"
    service = Service("/usr/bin/chromedriver") if Path("/usr/bin/chromedriver").exists() else Service()
    return webdriver.Chrome(options=opts, service=service)


def wait_idle(driver: Any, timeout: float = 120.0, settle: float = 1.5) -> None:
    """Wait until Shiny is not busy and no visible output recalculates, for ``settle`` seconds.

    Outputs on hidden tabs stay marked "recalculating" until shown (Shiny
    suspends them), so only visible ones count.
    """
    deadline = time.monotonic() + timeout
    quiet_since: float | None = None
    script = (
        "return document.documentElement.classList.contains('shiny-busy') || "
        "Array.from(document.querySelectorAll('.recalculating')).some(e => e.offsetParent !== null);"
    )
    while time.monotonic() < deadline:
        busy = bool(driver.execute_script(script))
        now = time.monotonic()
        if busy:
            quiet_since = None
        elif quiet_since is None:
            quiet_since = now
        elif now - quiet_since >= settle:
            return
        time.sleep(0.25)
    raise TimeoutError("Shiny stayed busy")


def visible_errors(driver: Any) -> list[str]:
    """Texts of the visible Shiny output errors (req() failures are silent and hidden)."""
    from selenium.webdriver.common.by import By

    out = []
    for el in driver.find_elements(By.CSS_SELECTOR, ".shiny-output-error"):
        classes = el.get_attribute("class") or ""
        if "shiny-output-error-silent" in classes or not el.is_displayed():
            continue
        out.append(" ".join(el.text.split()) or classes)
    return out


def notifications(driver: Any) -> list[str]:
    from selenium.webdriver.common.by import By

    return [" ".join(el.text.split()) for el in driver.find_elements(By.CSS_SELECTOR, ".shiny-notification")]


def plot_shown(driver: Any, page: str) -> bool:
    """Whether the page's main plot output holds an image."""
    from selenium.webdriver.common.by import By

    return bool(driver.find_elements(By.CSS_SELECTOR, f"#{page}-plot img"))


def select(driver: Any, element_id: str, text: str, timeout: float = 60.0) -> None:
    """Choose ``text`` in the select ``element_id`` once it exists."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait

    el = WebDriverWait(driver, timeout).until(lambda d: d.find_element(By.ID, element_id))
    Select(el).select_by_visible_text(text)


def options(driver: Any, element_id: str, timeout: float = 60.0) -> list[str]:
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select, WebDriverWait

    el = WebDriverWait(driver, timeout).until(lambda d: d.find_element(By.ID, element_id))
    return [o.text for o in Select(el).options]


def open_tab(driver: Any, value: str) -> None:
    from selenium.webdriver.common.by import By

    driver.find_element(By.CSS_SELECTOR, f"a[data-value='{value}']").click()


def check_pages(driver: Any, url: str, out: Path) -> list[dict[str, Any]]:
    """Visit every page and problem; one record per screenshot."""
    driver.get(url)
    wait_idle(driver)
    records: list[dict[str, Any]] = []
    for page in PAGES:
        open_tab(driver, page)
        wait_idle(driver)
        for problem in options(driver, f"{page}-problem"):
            select(driver, f"{page}-problem", problem)
            wait_idle(driver)
            select(driver, f"{page}-attribute", ATTRIBUTE)
            wait_idle(driver)
            shot = out / f"{page}-{problem}.png"
            driver.save_screenshot(str(shot))
            records.append(
                {
                    "page": page,
                    "problem": problem,
                    "screenshot": str(shot),
                    "plot": plot_shown(driver, page),
                    "errors": visible_errors(driver),
                    "notifications": notifications(driver),
                }
            )
    open_tab(driver, "database_info")
    for tab in ("Benchmark setup", "Planner Configuration"):
        open_tab(driver, tab)
        wait_idle(driver)
        shot = out / f"database_info-{tab.lower().replace(' ', '_')}.png"
        driver.save_screenshot(str(shot))
        records.append(
            {"page": "database_info", "problem": tab, "screenshot": str(shot), "plot": None,
             "errors": visible_errors(driver), "notifications": notifications(driver)}
        )
    return records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("database", type=Path, help="benchmark database (cbf-ompl bench's benchmark.db)")
    parser.add_argument("--out", type=Path, required=True, help="folder for the screenshots")
    parser.add_argument("--port", type=int, default=0, help="port for Planner Arena (default: a free one)")
    args = parser.parse_args(argv)
    if not args.database.is_file():
        parser.error(f"no such database: {args.database}")
    args.out.mkdir(parents=True, exist_ok=True)
    port = args.port or free_port()
    proc = start_arena(args.database, port, args.out / "plannerarena.log")
    driver = None
    try:
        with tempfile.TemporaryDirectory(prefix="arena-chromium-") as profile:
            driver = make_driver(profile)
            try:
                records = check_pages(driver, f"http://127.0.0.1:{port}/", args.out)
            finally:
                driver.quit()
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    for r in records:
        print(json.dumps(r))
    failed = [r for r in records if r["errors"]]
    missing = [r for r in records if r["page"] in ("performance", "progress") and not r["plot"]]
    print(f"{len(records)} views, {len(failed)} with errors, {len(missing)} without a plot", file=sys.stderr)
    return 1 if failed or missing else 0


if __name__ == "__main__":
    sys.exit(main())
