"""Leaderboard: store and migrations, roles, the hidden split, submit flow, the scoring queue,
rules, scoring, publishing, bad input. Store-level tests run on SQLite and PostgreSQL."""

from __future__ import annotations

import hashlib
import json
import os
import re
import stat
import threading
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np
import pytest
import sqlalchemy as sa
from test_leaderboard_support import db_url, make_split, write_pred  # noqa: F401

from cartbench.cli.main import build_parser, main
from cartbench.data import open_split
from cartbench.errors import CartbenchError
from cartbench.evaluation import build_report, evaluate
from leaderboard import migrations, rules
from leaderboard.columns import BY_KEY, COLUMNS, METRICS, TABLES, columns_of
from leaderboard.flow import Board
from leaderboard.hidden import MIN_SECRET_SEED, build_hidden_split
from leaderboard.render import render
from leaderboard.store import QuotaExceeded, Store

DAY1 = datetime(2025, 3, 1, 23, 59, tzinfo=timezone.utc)
DAY2 = datetime(2025, 3, 2, 0, 1, tzinfo=timezone.utc)


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    return make_split(tmp_path_factory.mktemp("split"))


@pytest.fixture(scope="module")
def hidden(split, tmp_path_factory):
    """The hidden split every board of these tests builds from ``split.full`` (the same files)."""
    return build_hidden_split(split.full, tmp_path_factory.mktemp("hidden"))


@pytest.fixture(scope="module")
def preds(hidden, tmp_path_factory):
    d = tmp_path_factory.mktemp("preds")
    single = hidden.labels["single"]
    return {
        "good": write_pred(single, d / "good.h5", seed=1, noise=0.01, method="good"),
        "bad": write_pred(single, d / "bad.h5", seed=2, noise=0.3, method="bad"),
        "mid": write_pred(single, d / "mid.h5", seed=3, noise=0.1, method="mid"),
        "pair": write_pred(hidden.labels["pair"], d / "pair.h5", seed=4, noise=0.05),
    }


@dataclass
class Setup:
    board: Board
    admin: str
    alpha: str
    beta: str


def _setup(tmp_path, split, db=None, **kw) -> Setup:
    b = Board(tmp_path / "board", db)
    _cfg, admin = b.init(split.full, **kw)
    return Setup(b, admin, b.add_team("alpha", admin_token=admin),
                 b.add_team("beta", admin_token=admin))  # fmt: skip


def _board(tmp_path, split, **kw):
    s = _setup(tmp_path, split, **kw)
    return s.board, s.alpha, s.beta


def _n_submissions(b: Board) -> int:
    return len(b.store.submissions())


def _stored_files(b: Board) -> list[Path]:
    return sorted(b.files.iterdir())


# store and migrations (SQLite and PostgreSQL) -----------------------------------------------
def test_fresh_database_is_at_latest_and_newer_is_refused(db_url):  # noqa: F811
    s = Store(db_url)
    assert s.version == migrations.LATEST == 4
    with s.engine.begin() as c:
        c.execute(sa.text("UPDATE schema_version SET version = :v"), {"v": migrations.LATEST + 1})
    s.close()
    with pytest.raises(CartbenchError, match=r"schema version at most 4.*got 5.*newer"):
        Store(db_url)


def test_upgrade_from_v1_keeps_rows(db_url):  # noqa: F811
    eng = sa.create_engine(db_url)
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
    s = Store(db_url)
    assert s.version == 4
    row = s.submission(1)
    # A row scored before tracks were recorded answered the full-circle-yaw (rotated) track,
    # and before input kinds were recorded the single-input file.
    assert (row.method, row.withdrawn, row.status, row.track, row.input_kind, row.attempts) == (
        "m", False, "scored", "rotated", "single", 0
    )
    s.store_results(1, {"t1_axis.avg": 1.5}, {"k": 1}, [], "now")
    assert s.results(1) == {"t1_axis.avg": 1.5}
    assert s.report(1) == {"k": 1}
    s.close()


def _queue_row(s: Store, digest: str = "sha256:aa") -> int:
    team = s.team("t")
    team_id = team.id if team is not None else s.add_team("t", "h", "x")
    sub_id, created = s.insert_submission(
        {"team_id": team_id, "digest": digest, "file_size": 1, "method": "m", "description": "",
         "settings": "{}", "created_at": "x", "status_at": "x", "day": "2025-03-01",
         "status": "received", "input_kind": "single"},
        [], quota=5,
    )  # fmt: skip
    assert created
    return sub_id


def test_queue_claims_are_leases(db_url):  # noqa: F811
    s = Store(db_url)
    sid = _queue_row(s)
    t = 1000.0
    first = s.claim("w1", t, 10.0)
    assert (first.id, first.lease_owner, first.attempts) == (sid, "w1", 1)
    assert s.claim("w2", t + 5, 10.0) is None  # leased to w1
    assert s.renew(sid, "w1", t + 20)
    assert s.claim("w2", t + 15, 10.0) is None  # renewed until t + 20
    # w1 stops renewing (died): after its lease runs out, w2 gets the row.
    second = s.claim("w2", t + 21, 10.0)
    assert (second.id, second.lease_owner, second.attempts) == (sid, "w2", 2)
    # The first worker, back too late, can neither renew nor store a result.
    assert not s.renew(sid, "w1", t + 40)
    assert not s.store_results(sid, {"t1_axis.avg": 9.0}, {}, [], "late", owner="w1")
    assert not s.set_status(sid, "failed", "late", owner="w1")
    assert s.store_results(sid, {"t1_axis.avg": 1.0}, {}, [], "now", owner="w2")
    row = s.submission(sid)
    assert (row.status, row.lease_owner, row.attempts) == ("scored", None, 2)
    assert s.results(sid) == {"t1_axis.avg": 1.0}
    assert s.claim("w3", t + 100, 10.0) is None  # nothing left
    s.close()


def test_queue_gives_up_after_max_attempts(db_url):  # noqa: F811
    s = Store(db_url)
    sid = _queue_row(s)
    for attempt in range(3):
        row = s.claim(f"w{attempt}", 100.0 * attempt, 10.0, max_attempts=3)
        assert row.attempts == attempt + 1
    assert s.claim("w9", 1000.0, 10.0, max_attempts=3) is None
    assert s.submission(sid).status == "failed"
    [m] = s.messages(sid)
    assert "expected a result within 3 attempts" in m.text
    assert s.used_today(s.team("t").id, "2025-03-01") == 0  # failed rows do not count
    s.close()


def test_concurrent_claims_give_each_row_to_one_worker(db_url):  # noqa: F811
    s = Store(db_url)
    ids = [_queue_row(s, f"sha256:{i:02x}") for i in range(4)]
    s.close()
    got: list = []
    barrier = threading.Barrier(6)

    def work(name):
        st = Store(db_url)
        try:
            barrier.wait()
            while (row := st.claim(name, 1000.0, 60.0)) is not None:
                got.append((row.id, name))
        finally:
            st.close()

    threads = [threading.Thread(target=work, args=(f"w{i}",)) for i in range(6)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert sorted(i for i, _ in got) == ids  # each row claimed exactly once


def test_board_files_are_private(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    b.submit(preds["good"], team="alpha", token=tok, method="m")
    mode = lambda p: stat.S_IMODE(os.stat(p).st_mode)  # noqa: E731
    assert mode(b.dir) == mode(b.files) == mode(b.dir / "private") == 0o700
    assert mode(b.dir / "leaderboard.sqlite") == 0o600
    [stored] = _stored_files(b)
    assert mode(stored) == 0o600
    for p in (b.dir / "private").iterdir():
        assert mode(p) == 0o600, p


# roles ------------------------------------------------------------------------------------
def test_operator_actions_need_the_admin_token(tmp_path, split, preds):
    s = _setup(tmp_path, split, daily_quota=5)
    b = s.board
    sid = b.submit(preds["good"], team="alpha", token=s.alpha, method="m").id
    for token in (None, "", "cbt_wrong", s.alpha):
        with pytest.raises(rules.BadToken, match="admin token"):
            b.add_team("gamma", admin_token=token)
        with pytest.raises(rules.BadToken, match="admin token"):
            b.rescore(sid, admin_token=token, replace=True)
        with pytest.raises(rules.BadToken, match="admin token"):
            b.configure(admin_token=token, daily_quota=1000)
    assert b.store.team("gamma") is None and b.config().daily_quota == 5
    # Re-running init is refused: the labels and the quota stay.
    before = b.config()
    with pytest.raises(CartbenchError, match="configured already"):
        b.init(split.full, daily_quota=1000)
    assert b.config() == before
    # The operator can.
    assert b.rescore(sid, admin_token=s.admin).same
    assert b.configure(admin_token=s.admin, daily_quota=7).daily_quota == 7
    assert b.add_team("gamma", admin_token=s.admin).startswith("cbt_")


def test_a_board_configured_with_a_labels_file_is_not_reused(tmp_path, split):
    b = Board(tmp_path / "board")
    b.store.set_settings({"labels_path": str(split.private), "labels_fingerprint": "sha256:ab",
                          "daily_quota": "5", "max_bytes": "100"})  # fmt: skip
    for call in (b.config, lambda: b.init(split.full)):
        with pytest.raises(CartbenchError, match="configured with a labels file"):
            call()


def test_no_team_side_option_names_a_labels_file():
    parser = build_parser()
    sub = parser._subparsers._group_actions[0].choices["leaderboard"]
    actions = sub._subparsers._group_actions[0].choices
    for name in ("submit", "mine", "withdraw", "rename"):
        flags = {f for a in actions[name]._actions for f in a.option_strings}
        assert not any("label" in f for f in flags), (name, flags)
    for name in ("rescore", "init", "config"):
        flags = {f for a in actions[name]._actions for f in a.option_strings}
        assert "--labels" not in flags, (name, flags)
    with pytest.raises(SystemExit) as e:
        main(["leaderboard", "submit", "p.h5", "--method", "m", "--labels", "FAKE.h5"])
    assert e.value.code == 2


def test_cli_probes_are_refused(tmp_path, split, preds, capsys):
    board = str(tmp_path / "board")
    assert main(["leaderboard", "init", "--board", board, "--split", str(split.full)]) == 0
    admin = capsys.readouterr().out.strip().splitlines()[-1]
    assert admin.startswith("cbt_")
    assert main(["leaderboard", "team", "add", "--board", board, "alpha"]) == 2
    assert "admin token" in capsys.readouterr().err
    assert main(["leaderboard", "team", "add", "--board", board, "--admin-token", admin,
                 "alpha"]) == 0  # fmt: skip
    tok = capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["leaderboard", "submit", str(preds["good"]), "--board", board, "--team", "alpha",
                 "--token", tok, "--method", "g"]) == 0  # fmt: skip
    assert main(["leaderboard", "rescore", "--board", board, "1", "--replace"]) == 2
    assert "admin token" in capsys.readouterr().err
    assert main(["leaderboard", "init", "--board", board, "--split", str(split.full),
                 "--daily-quota", "1000"]) == 2  # fmt: skip
    assert "configured already" in capsys.readouterr().err
    assert Board(board).config().daily_quota == rules.DEFAULT_DAILY_QUOTA


# the hidden split -------------------------------------------------------------------------
def test_public_files_hide_objects_and_the_single_file_the_after_cloud(split, hidden):
    with open_split(split.full) as d:
        original_ids = d.sample_ids
        object_ids = set(d.table("samples")["object_id"].astype(str))
        original_points = np.asarray(d.array("points"))
    for kind, after in (("single", False), ("pair", True)):
        path = hidden.public[kind]
        with h5py.File(path, "r") as h5:
            assert ("after_points" in h5["samples"]) is after
            assert bool(h5.attrs["has_after"]) is after
            assert "object_id" not in h5["samples"] and "seed" not in h5["samples"]
            cfg = json.loads(h5.attrs["generator_config"])
            assert cfg["seed"] == "withheld" and cfg["split_seed"] == "withheld"
        with open_split(path) as d:
            ids = d.sample_ids
            assert d.info.kind == "public" and d.info.fingerprint == hidden.fingerprints[kind]
            points = np.asarray(d.array("points"))
        assert all(re.fullmatch(r"s\d{6}", i) for i in ids), ids
        assert not any(o in i for i in ids for o in object_ids)
        # The same clouds in a secret order.
        order = [
            next(j for j in range(len(original_points))
                 if np.array_equal(original_points[j], points[k]))
            for k in range(len(points))
        ]  # fmt: skip
        assert sorted(order) == list(range(len(original_ids))) and order != sorted(order)
        with open_split(hidden.labels[kind]) as d:
            assert d.info.kind == "private" and d.info.has_after is after
            assert d.sample_ids == ids and d.info.fingerprint == hidden.fingerprints[kind]
    assert hidden.fingerprints["single"] != hidden.fingerprints["pair"]


def test_same_full_file_gives_the_same_hidden_split(split, hidden, tmp_path):
    again = build_hidden_split(split.full, tmp_path)
    assert again.fingerprints == hidden.fingerprints
    for kind in ("single", "pair"):
        with open_split(again.labels[kind]) as a, open_split(hidden.labels[kind]) as b:
            assert a.sample_ids == b.sample_ids
            assert np.array_equal(a.table("commands")["motion"], b.table("commands")["motion"])


def test_a_split_with_a_public_seed_is_refused(tmp_path, split):
    guessable = tmp_path / "test.h5"
    guessable.write_bytes(split.full.read_bytes())
    with h5py.File(guessable, "r+") as h5:
        cfg = json.loads(h5.attrs["generator_config"])
        cfg["seed"] = 0  # every preset's seed
        h5.attrs["generator_config"] = json.dumps(cfg, sort_keys=True)
    b = Board(tmp_path / "board")
    with pytest.raises(CartbenchError, match="got seed 0") as e:
        b.init(guessable)
    assert "cartbench leaderboard init --board DIR --preset default" in str(e.value)
    assert "--seed" in str(e.value) and not b.configured()
    for kind_file in (split.public, split.private):
        with pytest.raises(CartbenchError, match="expected a full test split"):
            b.init(kind_file)
    assert MIN_SECRET_SEED == 2**31


def test_init_generates_its_own_split_with_a_secret_seed(tmp_path, capsys):
    board = tmp_path / "board"
    args = ["leaderboard", "init", "--board", str(board), "--preset", "demo", "--categories",
            "cabinet", "--test-samples", "2"]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out
    kept = board / "private" / "generator_config.json"
    assert stat.S_IMODE(os.stat(kept).st_mode) == 0o600
    seed = json.loads(kept.read_text())["seed"]
    assert seed >= 2**62 and str(seed) not in out
    assert not (board / "private" / "generate").exists()
    b = Board(board)
    cfg = b.config()
    assert cfg.num_samples == 2 and f"public file (single input): {cfg.public['single']}" in out
    with open_split(cfg.labels["pair"]) as d:
        assert d.info.generator_config["seed"] == seed
        assert d.table("samples")["seed"].min() != 0


# the flow --------------------------------------------------------------------------------
def test_submit_validates_scores_stores_and_ranks(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    outs = {k: b.submit(p, team="alpha", token=tok, method=k) for k, p in preds.items()
            if k != "pair"}  # fmt: skip
    assert {o.status for o in outs.values()} == {"scored"}
    # Ranked by Table 1 average axis-direction error: less noise ranks first.
    assert b.ranking() == [outs["good"].id, outs["mid"].id, outs["bad"].id]
    assert outs["good"].rank == 1 and b.rank_of(outs["bad"].id) == 3
    # Stored numbers are the evaluation's numbers (against the board's single-input labels).
    rep = build_report(evaluate(preds["mid"], b.config().labels["single"]))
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
    with open_split(b.config().labels["single"]) as d:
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
    with pytest.raises(rules.NotAllowed, match="already submitted by another team"):
        b.submit(preds["good"], team="beta", token=tok_b, method="copy")
    assert _n_submissions(b) == 1
    assert len(_stored_files(b)) == 1  # the scored file stays


def test_pair_input_is_recorded_and_scored_with_the_pair_labels(tmp_path, split, preds):
    b, tok, _ = _board(tmp_path, split)
    out = b.submit(preds["pair"], team="alpha", token=tok, method="pair method")
    assert (out.status, out.input_kind) == ("scored", "pair")
    assert b.submission(out.id).input_kind == "pair"
    rep = build_report(evaluate(preds["pair"], b.config().labels["pair"]))
    want = rep["table1"]["rows"]["axis_direction_deg"]["avg"]
    assert b.store.results(out.id)["t1_axis.avg"] == want
    single = b.submit(preds["good"], team="alpha", token=tok, method="single method")
    assert single.input_kind == "single"
    html_path, md_path = render(b, tmp_path / "site")
    page = html_path.read_text("utf-8")
    assert f'data-id="{out.id}" data-input="pair"' in page
    assert f'data-id="{single.id}" data-input="single"' in page
    assert "pair method <span class=\"input\">(pair input)</span>" in page
    assert "<td>pair (with the after-cloud)</td>" in page and "<td>single (one cloud)</td>" in page
    assert "pair method (pair input)" in md_path.read_text("utf-8")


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
        assert _stored_files(b) == []  # an unscored file is not kept
    again = b.submit(junk, team="alpha", token=tok, method="m", now=DAY1)
    assert again.duplicate and again.status == "invalid" and _stored_files(b) == []
    assert b.store.used_today(b.team("alpha").id, "2025-03-01") == 0
    assert b.submit(preds["good"], team="alpha", token=tok, method="m", now=DAY1).status == "scored"
    with pytest.raises(QuotaExceeded, match=r"at most 1 counted submissions on 2025-03-01"):
        b.submit(preds["mid"], team="alpha", token=tok, method="m", now=DAY1)
    assert len(_stored_files(b)) == 1  # the refused file is not kept
    # A new UTC day, a new quota.
    assert b.submit(preds["mid"], team="alpha", token=tok, method="m", now=DAY2).status == "scored"


def test_wrong_fingerprint_is_invalid(tmp_path, split):
    b, tok, _ = _board(tmp_path, split)
    p = write_pred(split.full, tmp_path / "other.h5", fingerprint="sha256:" + "0" * 64)
    out = b.submit(p, team="alpha", token=tok, method="m")
    assert out.status == "invalid"
    texts = [m.text for m in out.messages if m.field == "data_fingerprint"]
    assert any("answer another data file" in t for t in texts)
    assert any("test_public_single.h5" in t and "test_public_pair.h5" in t for t in texts)
    # Predictions made on the generator's own public file (object-named ids) are refused too.
    own = write_pred(split.full, tmp_path / "own.h5", seed=5)
    assert b.submit(own, team="alpha", token=tok, method="m").status == "invalid"
    assert _stored_files(b) == []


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
    s = _setup(tmp_path, split)
    b, tok = s.board, s.alpha
    for bad in ("../x", "/etc", "a\x00b", "<script>", "", "a/b", "..", "x" * 65, "a b"):
        with pytest.raises(CartbenchError, match="team name"):
            b.add_team(bad, admin_token=s.admin)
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
    with pytest.raises(rules.BadToken, match="wrong or no token"):
        b.submit(preds["good"], team="alpha", token=tok_b, method="m")
    with pytest.raises(rules.BadToken, match="wrong or no token"):
        b.submit(preds["good"], team="alpha", token=None, method="m")
    sid = b.submit(preds["good"], team="alpha", token=tok, method="m").id
    alpha, beta = b.team_of_token(tok), b.team_of_token(tok_b)
    assert (alpha.name, beta.name) == ("alpha", "beta")
    with pytest.raises(rules.NotAllowed, match="another team's"):
        b.withdraw(sid, team_row=beta)
    with pytest.raises(rules.NotAllowed, match="another team's"):
        b.rename(sid, "stolen", team_row=beta)
    with pytest.raises(rules.NoSuchSubmission, match="got none"):
        b.withdraw(sid + 100, team_row=alpha)
    with pytest.raises(rules.BadToken, match="wrong or no token"):
        b.authenticate("alpha", tok_b)
    with pytest.raises(rules.BadToken, match="wrong or no token"):
        b.team_of_token("cbt_" + "x" * 43)
    b.rename(sid, "renamed", team_row=alpha)
    assert b.submission(sid).method == "renamed" and b.ranking() == [sid]
    b.withdraw(sid, team_row=alpha)
    assert b.ranking() == []


def test_rescore_gives_the_same_numbers(tmp_path, split, preds):
    s = _setup(tmp_path, split)
    b = s.board
    sid = b.submit(preds["mid"], team="alpha", token=s.alpha, method="m").id
    before = b.store.results(sid)
    out = b.rescore(sid, admin_token=s.admin)
    assert out.same and out.differences == []
    with b.store.engine.begin() as c:
        c.execute(sa.text("UPDATE results SET value = 99.0 WHERE key = 't1_axis.avg'"))
    out = b.rescore(sid, admin_token=s.admin, replace=True)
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
    assert _stored_files(b) == []


# concurrency -----------------------------------------------------------------------------
def _race(tmp_path, jobs, db=None):
    barrier = threading.Barrier(len(jobs))
    results: list = [None] * len(jobs)

    def run(i, job):
        board = Board(tmp_path / "board", db)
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


def test_same_file_at_the_same_moment_is_stored_once(tmp_path, split, preds, db_url):  # noqa: F811
    b, tok, _ = _board(tmp_path, split, db=db_url)
    job = lambda board: board.submit(preds["good"], team="alpha", token=tok, method="m")  # noqa: E731
    a, c = _race(tmp_path, [job, job], db_url)
    assert not isinstance(a, Exception) and not isinstance(c, Exception), (a, c)
    assert a.id == c.id and sorted([a.duplicate, c.duplicate]) == [False, True]
    assert _n_submissions(b) == 1 and b.submission(a.id).status == "scored"


def test_last_quota_slot_goes_to_exactly_one(tmp_path, split, preds, db_url):  # noqa: F811
    b, tok, _ = _board(tmp_path, split, db=db_url, daily_quota=1)
    jobs = [
        (lambda board, p=p: board.submit(p, team="alpha", token=tok, method="m", now=DAY1))
        for p in (preds["good"], preds["bad"])
    ]
    res = _race(tmp_path, jobs, db_url)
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
    assert main(["leaderboard", "init", "--board", board, "--split", str(split.full)]) == 0
    admin = capsys.readouterr().out.strip().splitlines()[-1]
    assert main(["leaderboard", "team", "add", "--board", board, "--admin-token", admin,
                 "alpha"]) == 0  # fmt: skip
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
        ["rescore", "1", "--admin-token", admin],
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
    for labels in b.config().labels.values():
        assert str(labels) not in blob and labels.name not in blob


def test_a_predict_file_goes_through_submit_score_render(tmp_path, split, capsys):
    board = str(tmp_path / "board")
    assert main(["leaderboard", "init", "--board", board, "--split", str(split.full)]) == 0
    admin = capsys.readouterr().out.strip().splitlines()[-1]
    public = Board(board).config().public["single"]
    pred = tmp_path / "geo.h5"
    args = ["predict", "--method", "geometric", "--data", str(public), "--out", str(pred)]
    assert main([*args, "--no-progress"]) == 0
    assert main(["leaderboard", "team", "add", "--board", board, "--admin-token", admin,
                 "geo"]) == 0  # fmt: skip
    tok = capsys.readouterr().out.strip().splitlines()[-1]
    sub = ["leaderboard", "submit", str(pred), "--board", board, "--team", "geo", "--token", tok]
    assert main([*sub, "--method", "geometric baseline"]) == 0
    assert "submission 1: scored (single input)\nrank 1 of 1" in capsys.readouterr().out
    assert main(["leaderboard", "render", "--board", board, "--out", str(tmp_path / "site")]) == 0
    page = (tmp_path / "site" / "index.html").read_text("utf-8")
    assert page.count('class="entry" data-id="1"') == 4  # Tables 1 (x3) and 2; no Table 3 here
