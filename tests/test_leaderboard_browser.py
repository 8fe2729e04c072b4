"""The board's page in a real headless browser (Debian's chromium + chromium-driver, selenium),
served by the HTTP service (uvicorn on 127.0.0.1, a free port): it loads, shows one row per
submission plus the paper's references, marks the pair-input entry, and sorts on a header click.
The served page is the rendered ``index.html``.

Skipped, with the reason, only when chromium, chromedriver or selenium is absent, and never in
CI (``CI=true``; .ci/run installs them), where their absence is a failure.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
import urllib.request

import pytest
from test_leaderboard_support import make_split, write_pred

from leaderboard.flow import Board
from leaderboard.render import render

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")
if os.environ.get("CI") == "true" and not (CHROMIUM and CHROMEDRIVER):
    raise RuntimeError("CI must run the browser test: chromium/chromedriver are missing")
webdriver = pytest.importorskip(
    "selenium.webdriver", reason="selenium is not installed (pip install selenium)"
)
pytestmark = pytest.mark.skipif(
    not (CHROMIUM and CHROMEDRIVER),
    reason="chromium/chromedriver not installed (apt-get install -y chromium chromium-driver)",
)


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    uvicorn = pytest.importorskip("uvicorn", reason="uvicorn is not installed")
    from leaderboard.server import create_app

    tmp = tmp_path_factory.mktemp("browser")
    split = make_split(tmp / "split")
    board = Board(tmp / "board")
    cfg, admin = board.init(split.full)
    tok = board.add_team("alpha", admin_token=admin)
    ids = []
    for seed, noise in ((1, 0.3), (2, 0.01), (3, 0.1)):
        labels = cfg.labels["pair" if seed == 3 else "single"]
        p = write_pred(labels, tmp / f"p{seed}.h5", seed=seed, noise=noise, method=f"m{seed}")
        ids.append(board.submit(p, team="alpha", token=tok, method=f"method-{seed}").id)
    render(board, tmp / "site")
    values = {i: board.store.results(i) for i in ids}
    ranking = board.ranking()
    board.close()
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = uvicorn.Server(
        uvicorn.Config(create_app(tmp / "board"), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline and thread.is_alive(), "the service did not start"
        time.sleep(0.05)
    url = f"http://127.0.0.1:{port}/"
    yield url, tmp / "site" / "index.html", values, ranking, ids[2]
    server.should_exit = True
    thread.join(timeout=30)


@pytest.fixture(scope="module")
def driver():
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=opts)
    yield d
    d.quit()


def _rows(driver, table: str) -> list[tuple[str, str]]:
    """(kind, id or method) of every body row of ``table``, in display order."""
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('table[data-table=\"' + arguments[0] + "
        "'\"] tbody tr')).map(r => [r.className, r.getAttribute('data-id') || "
        "r.cells[2].textContent]);",
        table,
    )


def _click(driver, table: str, key: str) -> None:
    driver.find_element(
        "css selector", f'table[data-table="{table}"] th[data-key="{key}"]'
    ).click()


def test_page_loads_and_sorts(site, driver):
    url, page, values, ranking, pair_id = site
    with urllib.request.urlopen(url, timeout=30) as r:
        assert r.read() == page.read_bytes()
    driver.get(url)
    assert driver.title == "cartbench leaderboard"
    marked = driver.execute_script(
        "return Array.from(document.querySelectorAll('table[data-table=\"t1_axis\"] "
        "tr[data-input=\"pair\"]')).map(r => [r.getAttribute('data-id'), "
        "r.cells[2].textContent]);"
    )
    assert marked == [[str(pair_id), "method-3 (pair input)"]]
    rows = _rows(driver, "t1_motion")
    entries = [int(i) for kind, i in rows if kind == "entry"]
    refs = [m for kind, m in rows if kind == "reference"]
    assert entries == ranking and len(entries) == 3
    assert refs == ["ANCSH*", "State Difference", "Cart w/o TTSA", "Cart", "Ditto* (pair input)"]

    # Revolute motion average, lower is better: first click ascending, empty cells last.
    key = "t1_motion.avg_revolute"
    paper = {"ANCSH*": 9.92, "State Difference": 9.03, "Cart w/o TTSA": 6.02, "Cart": 3.34,
             "Ditto* (pair input)": 5.19}  # fmt: skip
    cells = [(values[i][key], str(i)) for i in entries] + [(v, m) for m, v in paper.items()]
    want = [name for _v, name in sorted(cells)]
    _click(driver, "t1_motion", key)
    assert [i for _k, i in _rows(driver, "t1_motion")] == want
    th = driver.find_element("css selector", f'th[data-key="{key}"]')
    assert th.get_attribute("aria-sort") == "ascending"
    _click(driver, "t1_motion", key)
    assert [i for _k, i in _rows(driver, "t1_motion")] == want[::-1]
    assert th.get_attribute("aria-sort") == "descending"

    # Rank, lower is better: first click puts rank 1 first, the paper rows (no rank) last.
    _click(driver, "t1_motion", "rank")
    assert [i for _k, i in _rows(driver, "t1_motion")][:3] == [str(i) for i in ranking]
    _click(driver, "t1_motion", "rank")
    order = [i for _k, i in _rows(driver, "t1_motion")]
    assert order[:3] == [str(i) for i in ranking[::-1]] and set(order[3:]) == set(paper)

    # mAP, higher is better: the first click sorts descending, empty cells last. The cabinet
    # column is the 5th cell (Rank, Team, Method, Avg, cabinet); the paper has 3 cabinet values.
    _click(driver, "t2_map", "t2_map.cabinet")
    t2 = driver.find_element("css selector", 'th[data-key="t2_map.cabinet"]')
    assert t2.get_attribute("aria-sort") == "descending"
    got = driver.execute_script(
        "return Array.from(document.querySelectorAll('table[data-table=\"t2_map\"] tbody tr'))"
        ".map(r => r.cells[4].getAttribute('data-v'));"
    )
    want = sorted([values[i]["t2_map.cabinet"] for i in entries] + [48.7, 55.5, 73.1], reverse=True)
    assert [float(v) for v in got[:6]] == want and got[6:] == ["", ""]
