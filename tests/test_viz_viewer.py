"""``cartbench viewer``: the self-contained page, checked in headless Chromium (Debian's
chromium + chromium-driver, selenium): it loads without console errors, a sample switch and the
manipulated-cloud toggle redraw the canvases, and a screenshot is not blank.

The browser part is skipped, with the reason, only when chromium, chromedriver or selenium is
absent, and never in CI (``CI=true``; .ci/run installs them), where their absence is a failure.
"""

from __future__ import annotations

import io
import json
import os
import re
import shutil

import numpy as np
import pytest
from viz_support import reference_predictions

from cartbench.cli.main import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
if os.environ.get("CI") == "true" and not (CHROMIUM and CHROMEDRIVER):
    raise RuntimeError("CI must run the browser test: chromium/chromedriver are missing")
needs_browser = pytest.mark.skipif(
    not (CHROMIUM and CHROMEDRIVER),
    reason="chromium/chromedriver not installed (apt-get install -y chromium chromium-driver)",
)


@pytest.fixture(scope="module")
def page(tiny_split, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("viewer")
    preds = reference_predictions(tiny_split, tmp)
    out = tmp / "viewer.html"
    assert main(["viewer", str(tiny_split["test"]), "--pred", str(preds["oracle"]),
                 "--pred", str(preds["noisy-oracle"]), "--out", str(out)]) == 0
    return out


def _payload(path) -> dict:
    text = path.read_text(encoding="utf-8")
    m = re.search(r'<script id="viewer-data" type="application/json">(.*?)</script>', text,
                  re.S)
    return json.loads(m.group(1))


def test_page_is_self_contained_and_holds_every_sample(page, tiny_split):
    text = page.read_text(encoding="utf-8")
    assert "<script src" not in text and "<link rel=\"stylesheet\"" not in text
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", text)
    assert "http://" not in text and "https://" not in text
    data = _payload(page)
    assert data["format"] == "cartbench-viewer/1"
    from cartbench.data import open_split

    with open_split(tiny_split["test"]) as f:
        ids = list(f.sample_ids)
    assert [s["id"] for s in data["samples"]] == ids
    labels = [layer["label"] for layer in data["samples"][0]["layers"]]
    assert labels == ["truth", "oracle", "noisy-oracle"]
    assert any(" deg" in line for line in data["samples"][0]["layers"][2]["errors"])


def test_sample_choice_and_errors(tiny_split, tmp_path, capsys):
    out = tmp_path / "one.html"
    assert main(["viewer", str(tiny_split["test"]), "--sample", "1", "--out", str(out)]) == 0
    assert len(_payload(out)["samples"]) == 1
    again = tmp_path / "again.html"
    assert main(["viewer", str(tiny_split["test"]), "--sample", "1", "--out", str(again)]) == 0
    assert again.read_bytes() == out.read_bytes()
    assert main(["viewer", str(tiny_split["test"]), "--sample", "x/y/1", "--out",
                 str(tmp_path / "bad.html")]) == 2
    assert "expected --sample to be a sample id" in capsys.readouterr().err
    assert main(["viewer", str(tiny_split["test_public"]), "--out",
                 str(tmp_path / "bad.html")]) == 2
    assert "no labels and no --pred" in capsys.readouterr().err


@pytest.fixture(scope="module")
def driver():
    webdriver = pytest.importorskip(
        "selenium.webdriver", reason="selenium is not installed (pip install selenium)")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1300,900"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)
    yield d
    d.quit()


def _canvases(driver) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('.panel canvas')).map(c => c.toDataURL());")


@needs_browser
def test_viewer_in_headless_chromium(page, driver):
    from PIL import Image

    driver.get(page.as_uri())
    errors = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "WARNING")]
    assert errors == []
    assert driver.execute_script("return window.cartbenchViewer.draws") == 1
    first = _canvases(driver)
    assert len(first) == 3
    info = driver.find_element("id", "info").text
    ids = driver.execute_script(
        "return Array.from(document.querySelectorAll('#sample option')).map(o => o.textContent)")
    assert ids[0] in info

    driver.find_element("id", "next").click()
    assert driver.execute_script("return window.cartbenchViewer.sample") == 1
    assert driver.execute_script("return window.cartbenchViewer.draws") == 2
    assert ids[1] in driver.find_element("id", "info").text
    second = _canvases(driver)
    assert all(a != b for a, b in zip(first, second, strict=True))

    driver.find_element("id", "manipulated").click()
    manipulated = _canvases(driver)
    assert manipulated != second
    driver.find_element("css selector", ".layer-toggle[data-layer='1']").click()
    hidden = driver.execute_script(
        "return document.querySelector(\".panel[data-layer='1']\").classList.contains('hidden')")
    assert hidden
    assert [e for e in driver.get_log("browser") if e["level"] == "SEVERE"] == []

    shot = np.asarray(Image.open(io.BytesIO(driver.get_screenshot_as_png())).convert("L"),
                      np.float64)
    assert shot.std() > 10.0 and (shot < 160).mean() > 0.005
