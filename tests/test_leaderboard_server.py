"""The leaderboard's HTTP service and scoring workers, as separate processes: a real uvicorn
server (``cartbench leaderboard serve``) bound to 127.0.0.1 on a free port, workers
(``cartbench leaderboard worker``) scoring from the database queue. Concurrency and the killed
worker run on SQLite and PostgreSQL (PostgreSQL skipped, with the reason, when no server is
reachable; .ci/run starts one)."""

from __future__ import annotations

import http.client
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import h5py
import pytest
from test_leaderboard_support import DATABASES, database, make_split, write_pred

from cartbench.cli.main import main
from cartbench.data import open_split
from leaderboard import client
from leaderboard.columns import COLUMNS, rank_order
from leaderboard.flow import Board

pytest.importorskip("fastapi", reason="fastapi is not installed (pip install -e '.[leaderboard]')")
pytest.importorskip("uvicorn", reason="uvicorn is not installed (pip install -e '.[leaderboard]')")

ROOT = Path(__file__).resolve().parents[1]
TEAMS = ("t0", "t1", "t2", "t3", "t4")
PER_TEAM = 10  # accepted uploads per team (the daily quota); one more each is refused


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["OMP_NUM_THREADS"] = "1"
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cartbench", "leaderboard", *args]


@contextmanager
def serving(board_dir: Path, db: str):
    """``cartbench leaderboard serve`` in its own process; yields the base URL."""
    port = _free_port()
    log = open(board_dir.parent / f"serve-{port}.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        _cli("serve", "--board", str(board_dir), "--db", db, "--host", "127.0.0.1",
             "--port", str(port)),
        env=_env(), stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                if client.get(url, None, "/api/board", timeout=2)[0] == 200:
                    break
            except Exception:
                pass
            if proc.poll() is not None or time.monotonic() > deadline:
                log.flush()
                raise RuntimeError(f"server did not start: {Path(log.name).read_text()[-2000:]}")
            time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        log.close()


def _worker(board_dir: Path, db: str, *extra: str, prefix: list[str] | None = None):
    log = open(board_dir.parent / f"worker-{time.monotonic_ns()}.log", "w")  # noqa: SIM115
    cmd = _cli("worker", "--board", str(board_dir), "--db", db, "--poll", "0.1", *extra)
    if prefix is not None:
        cmd = [sys.executable, *prefix, *cmd[3:]]
    proc = subprocess.Popen(cmd, env=_env(), stdout=log, stderr=subprocess.STDOUT)
    proc.log_path = Path(log.name)
    log.close()
    return proc


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        p.wait(timeout=30)


def _wait_until(cond, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.2)


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    return make_split(tmp_path_factory.mktemp("split"))


@pytest.fixture(scope="module")
def preds(split, tmp_path_factory):
    """Predictions answering the hidden split built from ``split.full``: per team, PER_TEAM + 1
    distinct single-input files; and one pair-input file."""
    from leaderboard.hidden import build_hidden_split

    d = tmp_path_factory.mktemp("preds")
    hidden = build_hidden_split(split.full, d / "hidden")
    base = [
        write_pred(hidden.labels["single"], d / f"base-{i}.h5", seed=i, noise=0.02 + 0.01 * i)
        for i in range(PER_TEAM + 1)
    ]
    out = {}
    for team in TEAMS:
        out[team] = []
        for i, src in enumerate(base):
            # The same predictions under the team's own method name: a file of its own.
            p = d / f"{team}-{i}.h5"
            shutil.copy(src, p)
            with h5py.File(p, "a") as h5:
                h5.attrs["method"] = f"{team}-{i}"
            out[team].append(p)
    out["pair"] = write_pred(hidden.labels["pair"], d / "pair.h5", seed=999, noise=0.05)
    return out


def _new_board(root: Path, split, db: str, **kw):
    b = Board(root / "board", db)
    cfg, admin = b.init(split.full, **kw)
    tokens = {t: b.add_team(t, admin_token=admin) for t in TEAMS}
    return b, admin, tokens


# 50 concurrent uploads ----------------------------------------------------------------------
@pytest.mark.parametrize("kind", DATABASES)
def test_concurrent_uploads_are_neither_lost_nor_doubled(kind, split, preds, tmp_path):
    with database(kind, tmp_path) as db:
        b, _admin, tokens = _new_board(tmp_path, split, db, daily_quota=PER_TEAM)
        jobs = [(team, p) for team in TEAMS for p in preds[team]]
        with serving(b.dir, db) as url:
            workers = [_worker(b.dir, db, "--lease", "30") for _ in range(2)]
            try:
                with ThreadPoolExecutor(len(jobs)) as pool:
                    answers = list(pool.map(
                        lambda j: (j[0], *client.upload(url, tokens[j[0]], j[1], method=j[1].stem)),
                        jobs,
                    ))  # fmt: skip
                _wait_until(lambda: b.store.queued() == 0, 180, "the workers to score the queue")
                code, board_json = client.get(url, None, "/api/board")
                mine = {t: client.get(url, tokens[t], "/api/submissions")[1] for t in TEAMS}
            finally:
                _stop(workers)
        codes = sorted(c for _t, c, _b in answers)
        assert codes == [202] * (len(TEAMS) * PER_TEAM) + [429] * len(TEAMS), codes
        for _t, c, body in answers:
            if c == 429:
                assert "at most 10 counted submissions" in body["error"]
        accepted = sorted(body["id"] for _t, c, body in answers if c == 202)
        assert len(set(accepted)) == len(accepted) == 50  # none doubled
        rows = b.store.submissions()
        assert sorted(r.id for r in rows) == accepted  # none lost, no extra row
        assert {r.status for r in rows} == {"scored"} and {r.attempts for r in rows} == {1}
        assert {r.input_kind for r in rows} == {"single"}
        for r in rows:
            assert len(b.store.results(r.id)) == len(COLUMNS)
        # Ranks: the service's order is the ranking of the stored numbers.
        assert code == 200 and len(board_json["entries"]) == 50
        want = rank_order([(r.id, b.store.results(r.id)) for r in rows])
        assert [e["id"] for e in board_json["entries"]] == want
        assert [e["rank"] for e in board_json["entries"]] == list(range(1, 51))
        first = board_json["entries"][0]["values"]["t1_axis.avg"]
        assert first["unit"] == "deg" and first["value"] == b.store.results(want[0])[
            "t1_axis.avg"
        ]
        for t in TEAMS:
            assert mine[t]["team"] == t and len(mine[t]["submissions"]) == PER_TEAM
        # Only scored files are kept: the quota-refused ones are gone.
        assert len([p for p in b.files.iterdir() if p.suffix == ".h5"]) == 50
        assert not [p for p in b.files.iterdir() if p.name.startswith(".incoming")]
        b.close()


# a worker killed while scoring ---------------------------------------------------------------
SLOW_WORKER = """
import pathlib, sys, time
import leaderboard.flow as flow
marker, real = pathlib.Path(sys.argv[1]), flow.score
def slow(pred, labels):
    marker.write_text("scoring")
    time.sleep(120)
    return real(pred, labels)
flow.score = slow
from cartbench.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("kind", DATABASES)
def test_a_killed_worker_leaves_the_submission_to_the_next(kind, split, preds, tmp_path):
    with database(kind, tmp_path) as db:
        b, _admin, tokens = _new_board(tmp_path, split, db)
        out = b.submit(preds["t0"][0], team="t0", token=tokens["t0"], method="m", score_now=False)
        assert out.status == "received"
        marker = tmp_path / "scoring.marker"
        script = tmp_path / "slow_worker.py"
        script.write_text(SLOW_WORKER)
        # The slow worker takes the submission and is killed in the middle of scoring it.
        slow = _worker(b.dir, db, "--lease", "2", prefix=[str(script), str(marker)])
        try:
            _wait_until(marker.exists, 60, "the worker to start scoring")
        finally:
            os.kill(slow.pid, signal.SIGKILL)
            slow.wait(timeout=30)
        assert slow.returncode == -signal.SIGKILL
        row = b.submission(out.id)
        assert (row.status, row.attempts) == ("received", 1) and row.lease_owner is not None
        day = row.day
        assert b.store.used_today(row.team_id, day) == 1
        # The next worker waits out the dead one's lease, scores it and stops (queue empty).
        nxt = _worker(b.dir, db, "--lease", "2", "--exit-when-empty")
        assert nxt.wait(timeout=120) == 0, nxt.log_path.read_text()
        log = nxt.log_path.read_text()
        assert f"submission {out.id} claimed (attempt 2)" in log
        assert f"submission {out.id} scored" in log
        row = b.submission(out.id)
        assert (row.status, row.attempts, row.lease_owner) == ("scored", 2, None)
        assert len(b.store.results(out.id)) == len(COLUMNS)
        assert b.store.used_today(row.team_id, day) == 1  # counted once
        assert b.ranking() == [out.id]
        b.close()


# every probe over HTTP ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def service(split, tmp_path_factory):
    """A board on SQLite with its service and one worker, for the probes."""
    root = tmp_path_factory.mktemp("service")
    db = f"sqlite:///{root / 'board.sqlite'}"
    b, admin, tokens = _new_board(root, split, db, max_bytes=300_000)
    with serving(b.dir, db) as url:
        worker = _worker(b.dir, db, "--lease", "30")
        try:
            yield {"url": url, "board": b, "admin": admin, "tokens": tokens, "root": root}
        finally:
            _stop([worker])
            b.close()


def _raw(url: str, method: str, path: str, body=None, headers=None):
    """(status, JSON) of a request sent as given (``body`` an iterable is sent chunked)."""
    parts = urllib.parse.urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=60)
    try:
        chunked = body is not None and not isinstance(body, bytes)
        conn.request(method, path, body=body, headers=headers or {}, encode_chunked=chunked)
        r = conn.getresponse()
        raw = r.read()
        return r.status, (json.loads(raw) if raw.startswith(b"{") else raw)
    finally:
        conn.close()


def _stored(b: Board) -> list[str]:
    return sorted(p.name for p in b.files.iterdir())


def test_tokens_and_other_teams_submissions_are_refused(service, preds):
    url, tokens, b = service["url"], service["tokens"], service["board"]
    code, body = client.upload(url, tokens["t1"], preds["t1"][0], method="mine")
    assert code == 202 and body["status"] == "received" and body["input_kind"] == "single"
    sid = body["id"]
    for token in ("cbt_" + "x" * 43, "wrong", service["admin"]):
        code, err = client.upload(url, token, preds["t1"][1], method="x")
        assert code == 401 and "wrong or no token" in err["error"], err
        assert client.get(url, token, f"/api/submissions/{sid}")[0] == 401
    assert _raw(url, "GET", "/api/submissions")[0] == 401  # no Authorization header
    code, err = client.get(url, tokens["t2"], f"/api/submissions/{sid}")
    assert code == 403 and "another team's" in err["error"]
    code, err = _raw(url, "POST", f"/api/submissions/{sid}/withdraw",
                     headers={"Authorization": f"Bearer {tokens['t2']}"})  # fmt: skip
    assert code == 403 and "another team's" in err["error"]
    code, err = client.get(url, tokens["t2"], f"/api/submissions/{sid + 1000}")
    assert code == 404 and "got none" in err["error"]
    # The same file from another team is refused.
    code, err = client.upload(url, tokens["t2"], preds["t1"][0], method="copy")
    assert code == 403 and "already submitted by another team" in err["error"]
    # The owner sees its submission scored, with its numbers and units.
    body = client.wait_scored(url, tokens["t1"], sid, 60)
    assert body["status"] == "scored" and body["rank"] == 1
    assert body["values"]["t1_axis.avg"]["unit"] == "deg"
    assert not b.submission(sid).withdrawn


def test_bad_uploads_get_clear_errors_and_leave_nothing(service, tmp_path, preds):
    url, token, b = service["url"], service["tokens"]["t3"], service["board"]
    before = _stored(b)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"this is not an HDF5 file\n" * 100)
    code, body = client.upload(url, token, junk, method="junk")
    assert code == 422 and body["status"] == "invalid"
    assert "invalid prediction file" in body["error"]
    assert any("HDF5" in m["text"] for m in body["messages"]), body["messages"]
    assert _stored(b) == before
    auth = {"Authorization": f"Bearer {token}", "Content-Type": "application/octet-stream"}
    # Declared over the cap: refused before reading.
    big = b"x" * 400_000
    code, body = _raw(url, "POST", "/api/submissions?method=big", big, auth)
    assert code == 413, body
    assert "expected at most 300000 bytes, got 400000 (declared size" in body["messages"][0]["text"]
    # Not declared (chunked): cut off at the cap while streaming; nothing is stored.
    chunks = (big[i : i + 50_000] for i in range(0, len(big), 50_000))
    code, body = _raw(url, "POST", "/api/submissions?method=big", chunks, auth)
    assert code == 413, body
    assert "cut off while streaming; nothing was stored" in body["messages"][0]["text"]
    assert _stored(b) == before
    # A bad method name, and a missing one.
    code, body = client.upload(url, token, preds["t3"][0], method="m\x01")
    assert code == 400 and "method name" in body["error"]
    assert _stored(b) == before
    code, body = _raw(url, "POST", "/api/submissions", b"x", auth)  # no method name
    assert code == 400 and "query.method" in body["error"], body
    code, body = client.get(url, token, "/api/submissions/first")
    assert code == 400 and "path.sub_id" in body["error"], body
    # Recorded for the team (junk, declared big, streamed big), none counted.
    team = b.team("t3")
    assert [r.status for r in b.store.submissions(team.id)] == ["invalid"] * 3
    assert b.store.used_today(team.id, b.store.submissions(team.id)[0].day) == 0


def test_served_page_board_json_and_public_files(service, preds, tmp_path):
    url, token = service["url"], service["tokens"]["t4"]
    code, body = client.upload(url, token, preds["pair"], method="pair <b>method</b>")
    assert code == 202 and body["input_kind"] == "pair"
    client.wait_scored(url, token, body["id"], 60)
    parts = urllib.parse.urlsplit(url)
    conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=30)
    conn.request("GET", "/")
    r = conn.getresponse()
    page = r.read().decode("utf-8")
    assert r.status == 200 and "default-src 'none'" in r.getheader("Content-Security-Policy")
    conn.close()
    assert f'data-id="{body["id"]}" data-input="pair"' in page
    assert "pair &lt;b&gt;method&lt;/b&gt; <span class=\"input\">(pair input)</span>" in page
    code, board_json = client.get(url, None, "/api/board")
    [entry] = [e for e in board_json["entries"] if e["id"] == body["id"]]
    assert entry["input_kind"] == "pair" and entry["team"] == "t4"
    for kind, after in (("single", False), ("pair", True)):
        with urllib.request.urlopen(f"{url}/public/{kind}.h5", timeout=30) as resp:
            (tmp_path / f"{kind}.h5").write_bytes(resp.read())
        with open_split(tmp_path / f"{kind}.h5") as d:
            assert d.info.kind == "public" and d.info.has_after is after
            assert d.info.fingerprint == board_json["fingerprints"][kind]
            assert all(i.startswith("s") and "/" not in i for i in d.sample_ids)
    assert _raw(url, "GET", "/public/labels_single.h5")[0] == 404
    assert _raw(url, "GET", "/private/labels_single.h5")[0] == 404


def test_submit_from_a_method_authors_machine(service, preds, monkeypatch, capsys):
    url, token = service["url"], service["tokens"]["t0"]
    monkeypatch.setenv("CARTBENCH_LEADERBOARD_TOKEN", token)
    args = ["leaderboard", "submit", str(preds["t0"][3]), "--server", url, "--method",
            "from afar", "--wait", "60"]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "(single input)" in out and ": scored, single input, rank" in out
    assert main(["leaderboard", "mine", "--server", url]) == 0
    assert "from afar" in capsys.readouterr().out
    monkeypatch.setenv("CARTBENCH_LEADERBOARD_TOKEN", "cbt_wrong")
    assert main(args) == 2
    assert "HTTP 401" in capsys.readouterr().err
