"""``cartbench leaderboard ...``: host a leaderboard or submit to one (see leaderboard/README.md).

Operator (the board's directory and admin token): ``init`` (generates the board's hidden test
split with a secret seed, or takes one made so), ``config``, ``team add``, ``status``, ``show``,
``rescore``, ``render``, ``serve`` (the HTTP service), ``worker`` (scores the queue). Team:
``submit --server URL`` (or ``submit --board`` on the operator's machine), ``mine --server URL``,
``withdraw``, ``rename``. The board directory comes from ``--board`` (default
$CARTBENCH_LEADERBOARD_BOARD, else ``./cartbench-board``), the database from ``--db`` (default
$CARTBENCH_LEADERBOARD_DB, else ``<board>/leaderboard.sqlite``), a team's token from ``--token``
(default $CARTBENCH_LEADERBOARD_TOKEN), the admin token from ``--admin-token`` (default
$CARTBENCH_LEADERBOARD_ADMIN_TOKEN).

This command module composes packages: ``init`` generates the split with :mod:`generators` and
hands the file to :mod:`leaderboard`, which never imports the generators.
"""

from __future__ import annotations

import argparse
import os

NAME = "leaderboard"
HELP = "host a leaderboard (hidden split, teams, HTTP service, scoring worker) or submit to one"
ENV_BOARD = "CARTBENCH_LEADERBOARD_BOARD"
ENV_TOKEN = "CARTBENCH_LEADERBOARD_TOKEN"
ENV_ADMIN = "CARTBENCH_LEADERBOARD_ADMIN_TOKEN"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--board",
        default=os.environ.get(ENV_BOARD, "cartbench-board"),
        help="board directory (default $CARTBENCH_LEADERBOARD_BOARD or ./cartbench-board)",
    )
    p.add_argument("--db", default=None,
                   help="SQLAlchemy database URL (default $CARTBENCH_LEADERBOARD_DB or "
                   "sqlite:///<board>/leaderboard.sqlite)")  # fmt: skip


def _token(p: argparse.ArgumentParser) -> None:
    p.add_argument("--team", required=True, help="team name")
    p.add_argument("--token", default=None,
                   help="the team's token (default $CARTBENCH_LEADERBOARD_TOKEN)")  # fmt: skip


def _admin(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--admin-token",
        default=None,
        help="the board's admin token (default $CARTBENCH_LEADERBOARD_ADMIN_TOKEN)",
    )


def _limits(p: argparse.ArgumentParser) -> None:
    p.add_argument("--daily-quota", type=int, default=None,
                   help="counted submissions per team per UTC day (default 5)")  # fmt: skip
    p.add_argument("--max-mb", type=float, default=None,
                   help="largest prediction file accepted, in MiB (default 512)")  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="lb_command", metavar="ACTION", required=True)

    p = sub.add_parser("init", help="create a board: its hidden test split and admin token")
    _common(p)
    p.add_argument("--split", default=None,
                   help="a full test split (test.h5) generated with a secret seed; default: "
                   "generate one here with a secret seed")  # fmt: skip
    p.add_argument("--preset", default="default",
                   help="preset of the generated split (default: default)")  # fmt: skip
    p.add_argument("--track", choices=("canonical", "rotated"), default=None,
                   help="track of the generated split (default: the preset's)")  # fmt: skip
    p.add_argument("--categories", nargs="+", default=None,
                   help="categories of the generated split (default: the preset's)")  # fmt: skip
    p.add_argument("--test-samples", type=int, default=None,
                   help="test samples per category (default: the preset's)")  # fmt: skip
    p.add_argument("--workers", type=int, default=1, help="generation processes (default 1)")
    _limits(p)

    p = sub.add_parser("config", help="change the daily quota or size cap (operator)")
    _common(p)
    _admin(p)
    _limits(p)

    p = sub.add_parser("team", help="manage teams (operator)")
    tsub = p.add_subparsers(dest="team_command", metavar="ACTION", required=True)
    q = tsub.add_parser("add", help="register a team and print its token (shown once)")
    _common(q)
    _admin(q)
    q.add_argument("name", help="team name: A-Z a-z 0-9 _ . - (1-64 characters)")

    p = sub.add_parser("submit", help="submit a prediction file (to a server, or a local board)")
    _common(p)
    p.add_argument("pred", help="prediction file (cartbench-predictions HDF5)")
    p.add_argument("--server", default=None,
                   help="the board's service URL (http://host:port); the token from --token or "
                   "$CARTBENCH_LEADERBOARD_TOKEN")  # fmt: skip
    p.add_argument("--team", default=None, help="team name (a local board only)")
    p.add_argument("--token", default=None,
                   help="the team's token (default $CARTBENCH_LEADERBOARD_TOKEN)")  # fmt: skip
    p.add_argument("--method", required=True, help="method name shown on the board")
    p.add_argument("--description", default="", help="a short description of the method")
    p.add_argument("--paper-url", default=None, help="http(s) link to the paper")
    p.add_argument("--code-url", default=None, help="http(s) link to the code")
    p.add_argument("--wait", type=float, default=0.0,
                   help="with --server: seconds to wait for the score (default 0)")  # fmt: skip

    p = sub.add_parser("mine", help="a team's own submissions on a server, with messages")
    p.add_argument("--server", required=True, help="the board's service URL")
    p.add_argument("--token", default=None,
                   help="the team's token (default $CARTBENCH_LEADERBOARD_TOKEN)")  # fmt: skip
    p.add_argument("id", type=int, nargs="?", default=None, help="one submission (default all)")

    p = sub.add_parser("status", help="list submissions (all, or one team's) and quota use")
    _common(p)
    p.add_argument("--team", default=None, help="only this team's submissions")

    p = sub.add_parser("show", help="one submission: status, messages, results")
    _common(p)
    p.add_argument("id", type=int)

    p = sub.add_parser("rescore", help="score a submission again and compare (operator)")
    _common(p)
    _admin(p)
    p.add_argument("id", type=int)
    p.add_argument("--replace", action="store_true", help="store the new numbers")

    p = sub.add_parser("withdraw", help="take a submission of your team off the board")
    _common(p)
    p.add_argument("id", type=int)
    _token(p)

    p = sub.add_parser("rename", help="change the method name of a submission of your team")
    _common(p)
    p.add_argument("id", type=int)
    p.add_argument("--method", required=True)
    _token(p)

    p = sub.add_parser("render", help="write the board as index.html and leaderboard.md")
    _common(p)
    p.add_argument("--out", required=True, help="output directory")

    p = sub.add_parser("serve", help="run the HTTP service (uploads, status, board JSON, page)")
    _common(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")

    p = sub.add_parser("worker", help="score queued submissions (run one or more beside serve)")
    _common(p)
    p.add_argument("--lease", type=float, default=60.0,
                   help="seconds a claim lasts unless renewed; a dead worker's submission is "
                   "scored again after it (default 60)")  # fmt: skip
    p.add_argument("--poll", type=float, default=1.0,
                   help="seconds between looks at an empty queue (default 1)")  # fmt: skip
    p.add_argument("--exit-when-empty", action="store_true",
                   help="stop when no submission is queued")  # fmt: skip


def _messages(messages, limit: int = 30) -> None:
    for m in messages[:limit]:
        print(f"  {m}")
    if len(messages) > limit:
        print(f"  ... and {len(messages) - limit} more messages (cartbench leaderboard show ID)")


def _tok(args) -> str | None:
    return args.token if args.token is not None else os.environ.get(ENV_TOKEN)


def _admin_tok(args) -> str | None:
    return args.admin_token if args.admin_token is not None else os.environ.get(ENV_ADMIN)


def _max_bytes(args) -> int | None:
    return None if args.max_mb is None else max(1, int(args.max_mb * 1024 * 1024))


def run(args: argparse.Namespace) -> int:
    cmd = args.lb_command
    if cmd == "mine" or (cmd == "submit" and args.server):
        return _remote(args)
    if cmd == "serve":
        from leaderboard.server import serve

        serve(args.board, args.db, args.host, args.port)
        return 0
    from leaderboard import rules
    from leaderboard.flow import Board

    board = Board(args.board, args.db)
    try:
        return _dispatch(args, board, rules)
    finally:
        board.close()


def _print_messages(body: dict) -> None:
    for m in body.get("messages", [])[:30]:
        where = f"sample {m['sample_id']!r}: " if m.get("sample_id") is not None else ""
        print(f"  {m['level']}: {where}{m['field']}: {m['text']}")


def _print_remote(body: dict) -> None:
    kind = f", {body['input_kind']} input" if body.get("input_kind") else ""
    rank = f", rank {body['rank']}" if body.get("rank") else ""
    print(f"submission {body['id']}: {body['status']}{kind}{rank}")
    _print_messages(body)
    for key, v in sorted(body.get("values", {}).items()):
        if key.startswith("t1_") and key.endswith(".avg") and v["value"] is not None:
            print(f"  {key}: {v['value']:.3f} {v['unit']}")


def _remote(args) -> int:
    from cartbench.errors import CartbenchError
    from leaderboard import client

    token = _tok(args)
    if not token:
        raise CartbenchError(
            f"team token: expected --token or ${ENV_TOKEN}, got neither (the operator gives each "
            "team its token)"
        )
    if args.lb_command == "mine":
        path = "/api/submissions" if args.id is None else f"/api/submissions/{args.id}"
        code, body = client.get(args.server, token, path)
        if code != 200:
            raise client.ServerAnswer(code, body)
        if args.id is not None:
            _print_remote(body)
            return 0
        print(f"team {body['team']!r}:")
        for r in body["submissions"]:
            rank = r["rank"] if r["rank"] is not None else "-"
            print(f"  {r['id']:>5}  {r['method'][:30]:<30} {r['status']:<9} "
                  f"{r['input_kind'] or '-':<6} rank {rank}")  # fmt: skip
        return 0
    code, body = client.upload(
        args.server, token, args.pred, method=args.method, description=args.description,
        paper_url=args.paper_url, code_url=args.code_url,
    )  # fmt: skip
    if code == 422:
        print(f"submission {body['id']}: invalid; not scored, not counted:")
        _print_messages(body)
        return 1
    if code not in (200, 202):
        raise client.ServerAnswer(code, body)
    if body["duplicate"]:
        print(f"submission {body['id']}: this file was submitted before; status {body['status']}")
    else:
        print(f"submission {body['id']}: {body['status']} ({body['input_kind']} input)")
    if args.wait > 0 and body["status"] == "received":
        body = client.wait_scored(args.server, token, body["id"], args.wait)
        _print_remote(body)
    return 0 if body["status"] in ("received", "scored") else 1


def _init(args, board) -> int:
    import json
    import secrets
    import shutil

    from cartbench.errors import CartbenchError

    board.check_new()
    kw = {}
    if args.daily_quota is not None:
        kw["daily_quota"] = args.daily_quota
    if _max_bytes(args) is not None:
        kw["max_bytes"] = _max_bytes(args)
    if args.split is not None:
        cfg, admin = board.init(args.split, **kw)
    else:
        from generators.config import preset
        from generators.pipeline import generate

        base = preset(args.preset)
        n = base.samples["test"] if args.test_samples is None else args.test_samples
        if n < 1:
            raise CartbenchError(f"--test-samples: expected at least 1, got {n}")
        changes = {"samples": {"train": 0, "val": 0, "test": n},
                   "seed": 2**62 + secrets.randbits(62)}  # fmt: skip
        if args.track is not None:
            changes["track"] = args.track
        if args.categories:
            changes["categories"] = tuple(args.categories)
        config = base.replace(**changes)
        work = board.dir / "private" / "generate"
        shutil.rmtree(work, ignore_errors=True)
        work.mkdir(mode=0o700, parents=True)
        print(f"generating the board's test split ({args.preset}, {n} samples per category, "
              "secret seed) ...")  # fmt: skip
        generate(config, work, workers=args.workers, progress=False)
        cfg, admin = board.init(work / "test.h5", **kw)
        kept = board.dir / "private" / "generator_config.json"
        fd = os.open(kept, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w") as f:
            json.dump(config.to_dict(), f, indent=2, sort_keys=True)
        shutil.rmtree(work)
    print(f"board {board.dir}: {cfg.num_samples} test samples, track {cfg.track}; daily quota "
          f"{cfg.daily_quota}; size cap {cfg.max_bytes} bytes")  # fmt: skip
    for kind, path in cfg.public.items():
        print(f"  public file ({kind} input): {path}  fingerprint {cfg.fingerprints[kind]}")
    print("the board's admin token (shown once, keep it secret):")
    print(admin)
    return 0


def _config(args, board, rules) -> int:
    cfg = board.configure(admin_token=_admin_tok(args), daily_quota=args.daily_quota,
                          max_bytes=_max_bytes(args))  # fmt: skip
    print(f"board {board.dir}: daily quota {cfg.daily_quota}; size cap {cfg.max_bytes} bytes")
    return 0


def _team(args, board, rules) -> int:
    token = board.add_team(args.name, admin_token=_admin_tok(args))
    print(f"team {args.name!r} registered; its token (shown once, keep it secret):")
    print(token)
    return 0


def _submit(args, board, rules) -> int:
    if not args.team:
        from cartbench.errors import CartbenchError

        raise CartbenchError("submit: expected --server URL, or --team with a local --board")
    out = board.submit(
        args.pred, team=args.team, token=_tok(args), method=args.method,
        description=args.description, paper_url=args.paper_url, code_url=args.code_url,
    )  # fmt: skip
    kind = f" ({out.input_kind} input)" if out.input_kind else ""
    if out.duplicate:
        print(f"submission {out.id}: this file was submitted before; status {out.status}")
    else:
        print(f"submission {out.id}: {out.status}{kind}")
    if out.rank is not None:
        print(f"rank {out.rank} of {len(board.ranking())}")
    if out.status == "invalid":
        print("the file is invalid and was not scored (it does not count against the quota):")
    _messages(out.messages)
    return 0 if out.status == "scored" else 1


def _status(args, board, rules) -> int:
    team_id = board.team(args.team).id if args.team else None
    order = board.ranking()
    rows = board.store.submissions(team_id)
    print(f"{'id':>5}  {'team':<20} {'method':<30} {'status':<9} {'input':<6} {'day':<10} rank")
    for r in rows:
        rank = str(order.index(r.id) + 1) if r.id in order else "-"
        state = f"{r.status}{' (withdrawn)' if r.withdrawn else ''}"
        print(f"{r.id:>5}  {r.team[:20]:<20} {r.method[:30]:<30} {state:<9} "
              f"{r.input_kind or '-':<6} {r.day:<10} {rank}")  # fmt: skip
    if args.team:
        cfg = board.config()
        day = rules.utc_day(rules.now_utc())
        used = board.store.used_today(team_id, day)
        print(f"team {args.team!r}: {used} of {cfg.daily_quota} submissions used on {day} (UTC)")
    print(f"{board.store.queued()} submissions waiting for a worker")
    return 0


def _rescore(args, board, rules) -> int:
    out = board.rescore(args.id, admin_token=_admin_tok(args), replace=args.replace)
    if out.same:
        print(f"submission {out.id}: rescored; the same numbers in every column")
    else:
        print(f"submission {out.id}: rescored; {len(out.differences)} columns differ:")
        for k, old, new in out.differences[:30]:
            print(f"  {k}: stored {old!r}, now {new!r}")
    if out.replaced:
        print("the new numbers are stored")
    return 0 if out.same else 1


def _withdraw(args, board, rules) -> int:
    board.withdraw(args.id, team_row=board.authenticate(args.team, _tok(args)))
    print(f"submission {args.id}: withdrawn from the board")
    return 0


def _rename(args, board, rules) -> int:
    board.rename(args.id, args.method, team_row=board.authenticate(args.team, _tok(args)))
    print(f"submission {args.id}: method renamed")
    return 0


def _render(args, board, rules) -> int:
    from leaderboard.render import render

    for p in render(board, args.out):
        print(f"wrote {p}")
    return 0


def _worker(args, board, rules) -> int:
    from leaderboard.worker import run_worker

    board.config()
    run_worker(board, lease_s=args.lease, poll_s=args.poll,
               exit_when_empty=args.exit_when_empty,
               log=lambda m: print(m, flush=True))  # fmt: skip
    return 0


#: Sub-command -> handler(args, board, rules) on a local board; returns the exit status.
_HANDLERS = {
    "init": lambda args, board, rules: _init(args, board),
    "config": _config,
    "team": _team,
    "submit": _submit,
    "status": _status,
    "show": lambda args, board, rules: _show(board, args.id),
    "rescore": _rescore,
    "withdraw": _withdraw,
    "rename": _rename,
    "render": _render,
    "worker": _worker,
}


def _dispatch(args, board, rules) -> int:
    return _HANDLERS[args.lb_command](args, board, rules)


def _show(board, sub_id: int) -> int:
    from leaderboard.columns import TABLES, columns_of
    from leaderboard.render import fmt

    r = board.submission(sub_id)
    team = board.store.team_by_id(r.team_id)
    rank = board.rank_of(r.id)
    kind = f", {r.input_kind} input" if r.input_kind else ""
    print(f"submission {r.id}: team {team.name!r}, method {r.method!r}{kind}")
    print(f"  status {r.status}{' (withdrawn)' if r.withdrawn else ''}, submitted {r.created_at}, "
          f"rank {rank if rank is not None else '-'}")  # fmt: skip
    print(f"  file {r.digest or '(not stored: refused before reading)'}, {r.file_size} bytes")
    for what, v in (("description", r.description), ("paper", r.paper_url), ("code", r.code_url)):
        if v:
            print(f"  {what}: {v}")
    if r.settings and r.settings != "{}":
        print(f"  settings: {r.settings}")
    msgs = board.store.messages(r.id)
    if msgs:
        print(f"  messages ({len(msgs)}):")
        _messages(msgs)
    values = board.store.results(r.id)
    if values:
        for t in TABLES:
            cells = [(c, values.get(c.key)) for c in columns_of(t.id)]
            if all(v is None for _c, v in cells):
                continue
            print(f"  {t.title}:")
            print("    " + ", ".join(f"{c.heading} {fmt(v, c)} {c.spec.unit}" for c, v in cells))
    return 0
