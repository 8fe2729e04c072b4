"""Leaderboard: store and migrations, submit flow, rules, scoring, publishing, bad input."""

from __future__ import annotations

import hashlib
import re
import threading
from datetime import datetime, timezone

import h5py
import numpy as np
import pytest
import sqlalchemy as sa
from test_leaderboard_support import make_split, write_pred

from cartbench.cli.main import main
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.evaluation import build_report, evaluate
from leaderboard import migrations, rules
from leaderboard.columns import BY_KEY, COLUMNS, METRICS, TABLES, columns_of
from leaderboard.flow import Board
from leaderboard.render import render
from leaderboard.store import QuotaExceeded, Store

DAY1 = datetime(2025, 3, 1, 23, 59, tzinfo=timezone.utc)
DAY2 = datetime(2025, 3, 2, 0, 1, tzinfo=timezone.utc)


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    return make_split(tmp_path_factory.mktemp("split"))


@pytest.fixture(scope="module")
def preds(split, tmp_path_factory):
    d = tmp_path_factory.mktemp("preds")
    return {
        "good": write_pred(split.full, d / "good.h5", seed=1, noise=0.01, method="good"),
        "bad": write_pred(split.full, d / "bad.h5", seed=2, noise=0.3, method="bad"),
        "mid": write_pred(split.full, d / "mid.h5", seed=3, noise=0.1, method="mid"),
    }


def _board(tmp_path, split, **kw):
    b = Board(tmp_path / "board")
    b.init(split.private, **kw)
    return b, b.add_team("alpha"), b.add_team("beta")


def _n_submissions(b: Board) -> int:
    return len(b.store.submissions())


# store and migrations --------------------------------------------------------------------
def test_fresh_database_is_at_latest_and_newer_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    s = Store(url)
    assert s.version == migrations.LATEST == 3
    with s.engine.begin() as c:
        c.execute(sa.text("UPDATE schema_version SET version = :v"), {"v": migrations.LATEST + 1})
    s.close()
    with pytest.raises(CartbenchError, match=r"schema version at most 3.*got 4.*newer"):
        Store(url)


def test_upgrade_from_v1_keeps_rows(tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    eng = sa.create_engine(url)
    with eng.begin() as c:
        assert migrations.upgrade(c, 1) == 1
        c.execute(sa.text("INSERT INTO teams (name, token_hash, created_at) VALUES ('t', 'h', '')"))
        c.execute(
            sa.text(
                "INSERT INTO submissions (team_id, digest, file_size, method, description, "
                "settings, created_at, day, status, status_at) VALUES "
                "(1, 'sha256:ab', 10, 'm', '', '{}', 'x', '2025-01-01', 'scored', 'x')"
            )
        )
    eng.dispose()
    s = Store(url)
    assert s.version == 3
    row = s.submission(1)
    # A row scored before tracks were recorded answered the full-circle-yaw (rotated) track.
    assert (row.method, row.withdrawn, row.status, row.track) == ("m", False, "scored", "rotated")
    s.store_results(1, {"t1_axis.avg": 1.5}, {"k": 1}, [], "now")
    assert s.results(1) == {"t1_axis.avg": 1.5}
    assert s.report(1) == {"k": 1}


# the flow --------------------------------------------------------------------------------
def test_submit_validates_scores_stores_and_ranks(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    outs = {k: b.submit(p, team="alpha", token=tok, method=k) for k, p in preds.items()}
    assert {o.status for o in outs.values()} == {"scored"}
    # Ranked by Table 1 average axis-direction error: less noise ranks first.
    assert b.ranking() == [outs["good"].id, outs["mid"].id, outs["bad"].id]
    assert outs["good"].rank == 1 and b.rank_of(outs["bad"].id) == 3
    # Stored numbers are the evaluation's numbers.
    rep = build_report(evaluate(preds["mid"], split.private))
    stored = b.store.results(outs["mid"].id)
    assert set(stored) == {c.key for c in COLUMNS}
    assert stored["t1_axis.avg"] == rep["table1"]["rows"]["axis_direction_deg"]["avg"]
    assert stored["t1_motion.avg_prismatic"] == rep["table1"]["rows"]["motion"]["avg_prismatic"]
    assert stored["t2_map.cabinet"] == rep["table2"]["rows"]["mAP_pct"]["cabinet"]
    assert stored["t1_axis.revolute/oven"] is None  # no oven in this split
    # The file is stored by digest; the per-sample rows have no ground-truth column.
    row = b.submission(outs["mid"].id)
    digest = "sha256:" + hashlib.sha256(preds["mid"].read_bytes()).hexdigest()
    assert row.digest == digest
    assert b.stored_path(digest).read_bytes() == preds["mid"].read_bytes()
    rows = b.store.sample_rows(outs["mid"].id)
    with open_split(split.private) as d:
        assert [r["sample_id"] for r in rows] == d.sample_ids
    assert all(not k.endswith("_gt") for r in rows for k in r["metrics"])
    assert "file" not in b.store.report(outs["mid"].id)["data"]
    assert "generator_config" not in b.store.report(outs["mid"].id)["data"]


def test_duplicate_is_answered_with_the_existing_id(tmp_path, split, preds):
    b, tok, tok_b = _board(tmp_path, split)
    first = b.submit(preds["good"], team="alpha", token=tok, method="x")
    again = b.submit(preds["good"], team="alpha", token=tok, method="y")
    assert (again.id, again.duplicate, again.status) == (first.id, True, "scored")
    assert _n_submissions(b) == 1
    with pytest.raises(CartbenchError, match="already submitted by another team"):
        b.submit(preds["good"], team="beta", token=tok_b, method="copy")
    assert _n_submissions(b) == 1


def test_invalid_is_recorded_and_not_counted(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split, daily_quota=1)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"this is not an HDF5 file" * 10)
    raw = preds["good"].read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(raw[: len(raw) // 2])
    for f in (junk, truncated):
        out = b.submit(f, team="alpha", token=tok, method="m", now=DAY1)
        assert out.status == "invalid"
        assert any("HDF5" in m.text or "corrupt" in m.text for m in out.messages), out.messages
        assert b.store.messages(out.id) == out.messages
    assert b.store.used_today(b.team("alpha").id, "2025-03-01") == 0
    assert b.submit(preds["good"], team="alpha", token=tok, method="m", now=DAY1).status == "scored"
    with pytest.raises(QuotaExceeded, match=r"at most 1 counted submissions on 2025-03-01"):
        b.submit(preds["mid"], team="alpha", token=tok, method="m", now=DAY1)
    # A new UTC day, a new quota.
    assert b.submit(preds["mid"], team="alpha", token=tok, method="m", now=DAY2).status == "scored"


def test_wrong_fingerprint_is_invalid(tmp_path, split):
    b, tok, _ = _board(tmp_path, split)
    p = write_pred(split.full, tmp_path / "other.h5", fingerprint="sha256:" + "0" * 64)
    out = b.submit(p, team="alpha", token=tok, method="m")
    assert out.status == "invalid"
    [m] = [m for m in out.messages if m.field == "data_fingerprint"]
    assert "answer another data file" in m.text


def test_labels_file_must_match_the_board(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    with pytest.raises(CartbenchError, match="kind 'private' or 'full'"):
        b.submit(preds["good"], team="alpha", token=tok, method="m", labels=split.public)
    with pytest.raises(CartbenchError, match="kind 'private' or 'full'"):
        Board(tmp_path / "b2").init(split.public)


def test_oversize_is_refused_before_reading(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split, max_bytes=1000)
    size = preds["good"].stat().st_size
    out = b.submit(preds["good"], team="alpha", token=tok, method="m")
    assert out.status == "invalid"
    want = f"expected at most 1000 bytes, got {size} (refused before reading)"
    assert out.messages[0].text == want
    assert list(b.files.iterdir()) == []  # nothing was copied
    assert b.submission(out.id).digest is None


def test_names_and_links(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    for bad in ("../x", "/etc", "a\x00b", "<script>", "", "a/b", "..", "x" * 65, "a b"):
        with pytest.raises(CartbenchError, match="team name"):
            b.add_team(bad)
    for bad in ("m\x00", "", "   ", "x" * 201):
        with pytest.raises(CartbenchError, match="method name"):
            b.submit(preds["good"], team="alpha", token=tok, method=bad)
    for bad in ("javascript:alert(1)", "file:///etc/passwd", "https://", "http://a b", "ftp://x"):
        with pytest.raises(CartbenchError, match="code URL"):
            b.submit(preds["good"], team="alpha", token=tok, method="m", code_url=bad)
    assert rules.check_url("https://example.org/a?b=1", "x") == "https://example.org/a?b=1"
    assert _n_submissions(b) == 0


def test_tokens_can_be_typed_after_an_option_flag():
    # secrets.token_urlsafe can start with "-", which argparse reads as a flag:
    # CI once failed on exactly that; the prefix rules it out for every token.
    tokens = [rules.new_token() for _ in range(2000)]
    assert all(t.startswith("cbt_") and len(t) == 47 for t in tokens)
    assert len(set(tokens)) == len(tokens)


def test_tokens_guard_every_change(tmp_path, split, preds):
    b, tok, tok_b = _board(tmp_path, split)
    row = b.store.team("alpha")
    assert row.token_hash == hashlib.sha256(tok.encode()).hexdigest() and tok not in row.token_hash
    with pytest.raises(CartbenchError, match="wrong or no token"):
        b.submit(preds["good"], team="alpha", token=tok_b, method="m")
    with pytest.raises(CartbenchError, match="wrong or no token"):
        b.submit(preds["good"], team="alpha", token=None, method="m")
    sid = b.submit(preds["good"], team="alpha", token=tok, method="m").id
    with pytest.raises(CartbenchError, match="another team's"):
        b.withdraw(sid, team="beta", token=tok_b)
    with pytest.raises(CartbenchError, match="another team's"):
        b.rename(sid, "stolen", team="beta", token=tok_b)
    with pytest.raises(CartbenchError, match="wrong or no token"):
        b.withdraw(sid, team="alpha", token=tok_b)
    b.rename(sid, "renamed", team="alpha", token=tok)
    assert b.submission(sid).method == "renamed" and b.ranking() == [sid]
    b.withdraw(sid, team="alpha", token=tok)
    assert b.ranking() == []


def test_rescore_gives_the_same_numbers(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    sid = b.submit(preds["mid"], team="alpha", token=tok, method="m").id
    before = b.store.results(sid)
    out = b.rescore(sid)
    assert out.same and out.differences == []
    with b.store.engine.begin() as c:
        c.execute(sa.text("UPDATE results SET value = 99.0 WHERE key = 't1_axis.avg'"))
    out = b.rescore(sid, replace=True)
    assert out.differences == [("t1_axis.avg", 99.0, before["t1_axis.avg"])]
    assert b.store.results(sid) == before


def test_scoring_failure_is_recorded_and_redacted(tmp_path, split, preds, monkeypatch):
    b, tok, _ = _board(tmp_path, split, daily_quota=1)

    def boom(pred, labels):
        raise RuntimeError(f"cannot read {labels} ({labels.name})")

    monkeypatch.setattr("leaderboard.flow.score", boom)
    out = b.submit(preds["good"], team="alpha", token=tok, method="m", now=DAY1)
    assert out.status == "failed"
    [m] = out.messages
    assert m.text == "scoring failed: RuntimeError: cannot read <private labels> (<private labels>)"
    assert b.store.used_today(b.team("alpha").id, "2025-03-01") == 0


# concurrency -----------------------------------------------------------------------------
def _race(tmp_path, jobs):
    barrier = threading.Barrier(len(jobs))
    results: list = [None] * len(jobs)

    def run(i, job):
        board = Board(tmp_path / "board")
        try:
            barrier.wait()
            results[i] = job(board)
        except Exception as exc:  # collected and checked by the test
            results[i] = exc
        finally:
            board.close()

    threads = [threading.Thread(target=run, args=(i, j)) for i, j in enumerate(jobs)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


def test_same_file_at_the_same_moment_is_stored_once(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    job = lambda board: board.submit(preds["good"], team="alpha", token=tok, method="m")  # noqa: E731
    a, c = _race(tmp_path, [job, job])
    assert not isinstance(a, Exception) and not isinstance(c, Exception), (a, c)
    assert a.id == c.id and sorted([a.duplicate, c.duplicate]) == [False, True]
    assert _n_submissions(b) == 1 and b.submission(a.id).status == "scored"


def test_last_quota_slot_goes_to_exactly_one(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split, daily_quota=1)
    jobs = [
        (lambda board, p=p: board.submit(p, team="alpha", token=tok, method="m", now=DAY1))
        for p in (preds["good"], preds["bad"])
    ]
    res = _race(tmp_path, jobs)
    ok = [r for r in res if not isinstance(r, Exception)]
    refused = [r for r in res if isinstance(r, QuotaExceeded)]
    assert len(ok) == 1 and len(refused) == 1, res
    assert [s.status for s in b.store.submissions()] == ["scored"]


# publishing ------------------------------------------------------------------------------
def test_column_spec_declares_every_column_once():
    assert len(BY_KEY) == len(COLUMNS)
    assert {c.table for c in COLUMNS} == {t.id for t in TABLES}
    assert all(m.better in ("lower", "higher") for m in METRICS.values())
    assert METRICS["map_pct"].better == "higher" and METRICS["axis_deg"].better == "lower"
    assert len(columns_of("t1_axis")) == 12 and len(columns_of("t2_map")) == 10


def test_render_escapes_and_is_self_contained(tmp_path, split, preds):
    b, tok, tok_b = _board(tmp_path, split)
    b.submit(preds["good"], team="alpha", token=tok, method="<script>alert(1)</script>",
             description='<img src=x onerror="alert(2)"> | *bold*',
             code_url='https://example.org/"><script>alert(3)</script>')  # fmt: skip
    b.submit(preds["bad"], team="beta", token=tok_b, method="plain")
    html_path, md_path = render(b, tmp_path / "site")
    page = html_path.read_text("utf-8")
    assert page.count("<script>") == 1  # ours
    assert "alert(1)" in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "<img" not in page and "&lt;img src=x onerror=&quot;alert(2)&quot;&gt;" in page
    assert 'href="https://example.org/&quot;&gt;&lt;script&gt;alert(3)&lt;/script&gt;"' in page
    assert not re.search(r"<(link|img|iframe)\b|\bsrc=\"", page)
    assert "default-src 'none'" in page
    md = md_path.read_text("utf-8")
    assert "&lt;script&gt;alert\\(1\\)&lt;/script&gt;" in md and "<script>" not in md
    assert "\\| \\*bold\\*" in md
    assert "(https://example.org/%22%3E%3Cscript%3Ealert%283%29%3C/script%3E)" in md
    # One row per scored submission in each table, then the paper's references.
    t1 = page.split('<section id="t1_axis">')[1].split("</section>")[0]
    assert t1.count('class="entry"') == 2 and t1.count('class="reference"') == 5
    assert "Cart" in t1 and "paper (reference)" in t1
    # Headers carry the spec's unit, direction and decimals.
    assert 'data-key="t2_map.avg" data-better="higher"' in page
    assert 'data-key="t1_position.avg" data-better="lower"' in page
    t1p = page.split('<section id="t1_position">')[1].split("</section>")[0]
    val = b.store.results(1)["t1_position.avg"]
    assert f'data-v="{val!r}">{val:.3f}</td>' in t1p
    # Same database, same bytes.
    first = (html_path.read_bytes(), md_path.read_bytes())
    render(b, tmp_path / "site")
    assert (html_path.read_bytes(), md_path.read_bytes()) == first


def _label_strings(private) -> set[str]:
    out = set()
    with open_split(private) as d:
        cmds = d.table("commands")
    for m in np.asarray(cmds["motion"], np.float64):
        out |= {repr(float(m)), f"{m:.6f}", f"{np.degrees(m):.6f}"}
    for a in np.asarray(cmds["axis"], np.float32):
        out |= {str(a), str(a.tolist()), str(a.astype(np.float64).tolist())}
        out |= {f"{x:.6f}" for x in a if abs(x) > 1e-3}
    for p in np.asarray(cmds["pivot"], np.float32):
        if np.isfinite(p).all():
            out |= {str(p), str(p.tolist())} | {f"{x:.6f}" for x in p if abs(x) > 1e-3}
    return out


def test_labels_never_appear_in_any_output(tmp_path, split, preds, capsys):
    board = str(tmp_path / "board")
    site = tmp_path / "site"
    assert main(["leaderboard", "init", "--board", board, "--labels", str(split.private)]) == 0
    assert main(["leaderboard", "team", "add", "--board", board, "alpha"]) == 0
    tok = capsys.readouterr().out.strip().splitlines()[-1]
    junk = tmp_path / "junk.h5"
    with h5py.File(junk, "w") as f:
        f.attrs["format"] = "cartbench-predictions"
    runs = [
        ["submit", str(preds["good"]), "--team", "alpha", "--token", tok, "--method", "g"],
        ["submit", str(preds["good"]), "--team", "alpha", "--token", tok, "--method", "g"],
        ["submit", str(junk), "--team", "alpha", "--token", tok, "--method", "j"],
        ["submit", str(preds["bad"]), "--team", "alpha", "--token", "wrong", "--method", "b"],
        ["status", "--team", "alpha"],
        ["show", "1"],
        ["show", "2"],
        ["rescore", "1"],
        ["render", "--out", str(site)],
    ]
    codes = [main(["leaderboard", r[0], "--board", board, *r[1:]]) for r in runs]
    assert codes == [0, 0, 1, 2, 0, 0, 0, 0, 0]
    captured = capsys.readouterr()
    texts = [captured.out, captured.err]
    texts += [(site / n).read_text("utf-8") for n in ("index.html", "leaderboard.md")]
    b = Board(board)
    texts += [str(m) for s in b.store.submissions() for m in b.store.messages(s.id)]
    texts += [str(b.store.report(1))]
    blob = "\n".join(texts)
    assert "submission 1: scored" in blob and "wrong or no token" in blob
    leaked = sorted(s for s in _label_strings(split.private) if s in blob)
    assert leaked == []
    assert str(split.private) not in blob and split.private.name not in blob


def test_a_predict_file_goes_through_submit_score_render(tmp_path, split, capsys):
    pred = tmp_path / "geo.h5"
    args = ["predict", "--method", "geometric", "--data", str(split.public), "--out", str(pred)]
    assert main([*args, "--no-progress"]) == 0
    board = str(tmp_path / "board")
    assert main(["leaderboard", "init", "--board", board, "--labels", str(split.private)]) == 0
    assert main(["leaderboard", "team", "add", "--board", board, "geo"]) == 0
    tok = capsys.readouterr().out.strip().splitlines()[-1]
    sub = ["leaderboard", "submit", str(pred), "--board", board, "--team", "geo", "--token", tok]
    assert main([*sub, "--method", "geometric baseline"]) == 0
    assert "submission 1: scored\nrank 1 of 1" in capsys.readouterr().out
    assert main(["leaderboard", "render", "--board", board, "--out", str(tmp_path / "site")]) == 0
    page = (tmp_path / "site" / "index.html").read_text("utf-8")
    assert page.count('class="entry" data-id="1"') == 4  # Tables 1 (x3) and 2; no Table 3 here
