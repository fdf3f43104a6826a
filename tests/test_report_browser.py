"""``summary.html`` in a real browser: headless Chromium parses it, and its figure and calibration plot load.

Skipped when no Chromium is installed (``setup.sh dev`` installs the Debian package ``chromium``).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tmm_prob.experiments import RunConfig, run_comparison
from tmm_prob.report import write_report

CHROMIUM = next((p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None)
pytestmark = [
    pytest.mark.skipif(CHROMIUM is None, reason="no Chromium (chromium, chromium-browser or google-chrome) on PATH; "
                                                "`apt-get install chromium` to run these tests"),
    pytest.mark.slow,
]
SHORT = RunConfig(duration_s=3.0, metrics_every=3, expected_smcc_samples=16, checkpoints=3)
#: matplotlib's tab:orange (the person's path; a curve of the calibration plot): no text of the page has it.
ORANGE = np.array([255, 127, 14])


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    return write_report(run_comparison(SHORT), tmp_path_factory.mktemp("browser") / "report")


def _chromium(tmp: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox", "--no-first-run", "--hide-scrollbars",
           "--disable-dev-shm-usage", f"--user-data-dir={tmp / 'profile'}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)


def _screenshot(page: Path, tmp: Path, name: str) -> np.ndarray:
    from PIL import Image

    png = tmp / name
    proc = _chromium(tmp, f"--screenshot={png}", "--window-size=1200,2000", page.as_uri())
    assert png.is_file(), f"no screenshot: {proc.stderr[-2000:]}"
    return np.asarray(Image.open(png).convert("RGB"))


def _orange_pixels(img: np.ndarray) -> int:
    return int((np.abs(img.astype(int) - ORANGE).max(axis=2) < 40).sum())


def test_the_browser_parses_the_page(report, tmp_path):
    proc = _chromium(tmp_path, "--dump-dom", (report / "summary.html").as_uri())
    dom = proc.stdout
    assert "<table" in dom and dom.count("<tr>") == 3, proc.stderr[-2000:]  # heading + one row per estimator
    assert 'src="figure.png"' in dom and 'src="calibration.png"' in dom
    for heading in ("Verdict", "The numbers", "The figure", "Uncertainty and calibration", "Definitions"):
        assert f">{heading}</h2>" in dom


def test_the_images_load(report, tmp_path):
    shot = _screenshot(report / "summary.html", tmp_path, "report.png")
    assert shot.shape[:2] == (2000, 1200)
    colours = len(np.unique(shot.reshape(-1, 3), axis=0))
    assert colours > 1000 and _orange_pixels(shot) > 200  # the figure's colours, not a blank page
    # the same page with its images gone: the test above could fail
    bare = tmp_path / "bare"
    shutil.copytree(report, bare)
    for png in bare.glob("*.png"):
        png.unlink()
    empty = _screenshot(bare / "summary.html", tmp_path, "bare.png")
    assert _orange_pixels(empty) == 0
    assert len(np.unique(empty.reshape(-1, 3), axis=0)) < colours / 2
