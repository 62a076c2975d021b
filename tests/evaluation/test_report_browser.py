"""The HTML report in a real browser: headless Chromium (Debian's `chromium` and
`chromium-driver`, driven by Selenium) opens report.html from a file:// URL. A script error, an
image that does not load, or a page without the report's title and Table II fails the test; two
doctored copies of the page (a broken image, a throwing script) prove that the checks can fail.

Where Chromium is missing the test fails under CI (the `CI` variable, which .ci/run sets) and
is skipped elsewhere, with the install command as the reason."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import pytest
from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from tiny_eval import tiny_eval_config

from evaluation import report, stage

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM, CHROMEDRIVER = Path("/usr/bin/chromium"), Path("/usr/bin/chromedriver")
INSTALL = "apt-get update && apt-get install -y chromium chromium-driver  (as root, Debian)"
# no sandbox (CI runs as root), no GPU; the background-networking flags keep Chromium from
# calling home (updates, sync, QUIC probes), which floods a closed network
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage")  # a container's small /dev/shm crashes Chromium's tabs

# Waits until every <img> has loaded or failed (lazy ones made eager, else they would never
# load off screen), then reads them back.
_IMAGES_JS = """
const done = arguments[arguments.length - 1];
const imgs = Array.from(document.images);
for (const img of imgs) img.loading = "eager";
Promise.allSettled(imgs.map(img => img.decode())).then(() => done(
    imgs.map(img => [img.complete, img.naturalWidth, img.getAttribute("src").slice(0, 60)])));
"""


class Page(NamedTuple):
    title: str
    headings: list[str]  # the text of every <h1> and <h2>, in order
    images: int
    problems: list[str]  # script errors, SEVERE console messages, images that did not load


def load(driver: webdriver.Chrome, path: Path) -> Page:
    """Open ``path`` and collect what is wrong with it."""
    driver.get_log("browser")  # drop what an earlier page left
    driver.get(path.resolve().as_uri())  # returns after the load event
    images = driver.execute_async_script(_IMAGES_JS)
    problems = [f"image did not load: {src}…" for complete, width, src in images
                if not complete or width == 0]
    # uncaught exceptions and rejections come as SEVERE "javascript" entries, failed
    # resources as SEVERE "network" ones
    problems += [f"console {e['source']}: {e['message']}" for e in driver.get_log("browser")
                 if e["level"] == "SEVERE"]
    headings = driver.execute_script(
        "return Array.from(document.querySelectorAll('h1, h2'), h => h.textContent)")
    return Page(driver.title, headings, len(images), problems)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    missing = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.is_file()]
    if missing:
        msg = f"{' and '.join(missing)} missing; install Debian's Chromium: {INSTALL}"
        if os.environ.get("CI"):
            pytest.fail(msg)
        pytest.skip(msg)
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tmp_path_factory.mktemp('chromium')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})  # console → get_log
    # the driver's path given: Selenium Manager (which downloads drivers) never runs
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    driver.set_page_load_timeout(30)
    driver.set_script_timeout(30)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def report_html(synth_dir: Path, etl_small: Path, tmp_path_factory: pytest.TempPathFactory
                ) -> Path:
    """A real report of the session's tiny synthetic logs with the expert-rules scorer (no
    trained model), plus one training-curves PNG so the page embeds at least one image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tmp = tmp_path_factory.mktemp("browser_report")
    cfg = tiny_eval_config(synth_dir, etl_small, tmp)
    curves = cfg.path("models") / cfg.scenarios.types[0] / "curves.png"
    curves.parent.mkdir(parents=True)
    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1, 2], [1.0, 0.5, 0.4])
    fig.savefig(curves, dpi=50)
    plt.close(fig)
    stage.run(cfg, progress=False)
    report.run(cfg)
    return cfg.path("reports") / "report.html"


def test_report_renders_in_chromium(browser: webdriver.Chrome, report_html: Path) -> None:
    page = load(browser, report_html)
    assert page.problems == []
    assert "FLoRA-pipeline" in page.title
    assert page.headings and "FLoRA-pipeline" in page.headings[0]
    assert any(h.startswith("Table II") for h in page.headings), page.headings
    # the report embeds models/<type>/curves.png where it exists (the fixture writes one):
    # without any image the image check would test nothing
    assert page.images >= 1


def _doctored(page: Path, name: str, extra: str) -> Path:
    """A copy of ``page`` beside it (same folder, so relative links resolve alike), named
    ``name``.html, with ``extra`` appended to its body."""
    src = page.read_text()
    assert "</body>" in src
    copy = page.with_name(f"{name}.html")
    copy.write_text(src.replace("</body>", extra + "</body>"))
    return copy


def test_checks_catch_a_broken_image(browser: webdriver.Chrome, report_html: Path) -> None:
    bad = _doctored(report_html, "broken_image", '<img src="data:image/png;base64,AAAA" alt="x">'
                                               '<img src="no-such-figure.png" alt="y">')
    problems = load(browser, bad).problems
    assert any(p.startswith("image did not load: data:image/png;base64,AAAA") for p in problems)
    assert any(p.startswith("image did not load: no-such-figure.png") for p in problems)


def test_checks_catch_a_script_error(browser: webdriver.Chrome, report_html: Path) -> None:
    bad = _doctored(report_html, "script_error",
                    '<script>throw new Error("doctored-page-error")</script>')
    problems = load(browser, bad).problems
    assert any("javascript" in p and "doctored-page-error" in p for p in problems), problems
