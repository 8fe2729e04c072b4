"""``cartbench leaderboard ...``: run a leaderboard (see leaderboard/README.md).

Sub-commands: ``init``, ``team add``, ``submit``, ``status``, ``show``, ``rescore``,
``withdraw``, ``rename``, ``render``. The board directory comes from ``--board`` (default
$CARTBENCH_LEADERBOARD_BOARD, else ``./cartbench-board``), the database from ``--db`` (default
$CARTBENCH_LEADERBOARD_DB, else ``<board>/leaderboard.sqlite``), a team's token from ``--token``
(default $CARTBENCH_LEADERBOARD_TOKEN).
"""

from __future__ import annotations

import argparse
import os

NAME = "leaderboard"
HELP = "run the leaderboard: register teams, accept and score submissions, publish the board"
ENV_BOARD = "CARTBENCH_LEADERBOARD_BOARD"
ENV_TOKEN = "CARTBENCH_LEADERBOARD_TOKEN"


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


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="lb_command", metavar="ACTION", required=True)

    p = sub.add_parser("init", help="configure a board with the private labels of its test split")
    _common(p)
    p.add_argument("--labels", required=True, help="the test split's labels (kind private or full)")
    p.add_argument(
        "--daily-quota",
        type=int,
        default=None,
        help="counted submissions per team per UTC day (default 5)",
    )
    p.add_argument("--max-mb", type=float, default=None,
                   help="largest prediction file accepted, in MiB (default 512)")  # fmt: skip

    p = sub.add_parser("team", help="manage teams")
    tsub = p.add_subparsers(dest="team_command", metavar="ACTION", required=True)
    q = tsub.add_parser("add", help="register a team and print its token (shown once)")
    _common(q)
    q.add_argument("name", help="team name: A-Z a-z 0-9 _ . - (1-64 characters)")

    p = sub.add_parser("submit", help="submit a prediction file: validate, score and rank it")
    _common(p)
    p.add_argument("pred", help="prediction file (cartbench-predictions HDF5)")
    _token(p)
    p.add_argument("--method", required=True, help="method name shown on the board")
    p.add_argument("--description", default="", help="a short description of the method")
    p.add_argument("--paper-url", default=None, help="http(s) link to the paper")
    p.add_argument("--code-url", default=None, help="http(s) link to the code")
    p.add_argument("--labels", default=None,
                   help="labels file to score with (default: the one given to init; its "
                   "fingerprint must match)")  # fmt: skip

    p = sub.add_parser("status", help="list submissions (all, or one team's) and quota use")
    _common(p)
    p.add_argument("--team", default=None, help="only this team's submissions")

    p = sub.add_parser("show", help="one submission: status, messages, results")
    _common(p)
    p.add_argument("id", type=int)

    p = sub.add_parser("rescore", help="score a stored submission again and compare the numbers")
    _common(p)
    p.add_argument("id", type=int)
    p.add_argument("--replace", action="store_true", help="store the new numbers")
    p.add_argument("--labels", default=None, help="labels file (default: the board's)")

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


def _messages(messages, limit: int = 30) -> None:
    for m in messages[:limit]:
        print(f"  {m}")
    if len(messages) > limit:
        print(f"  ... and {len(messages) - limit} more messages (cartbench leaderboard show ID)")


def _tok(args) -> str | None:
    return args.token if args.token is not None else os.environ.get(ENV_TOKEN)


def run(args: argparse.Namespace) -> int:
    from leaderboard import rules
    from leaderboard.flow import Board

    board = Board(args.board, args.db)
    try:
        return _dispatch(args, board, rules)
    finally:
        board.close()


def _dispatch(args, board, rules) -> int:
    cmd = args.lb_command
    if cmd == "init":
        kw = {}
        if args.daily_quota is not None:
            kw["daily_quota"] = args.daily_quota
        if args.max_mb is not None:
            kw["max_bytes"] = max(1, int(args.max_mb * 1024 * 1024))
        cfg = board.init(args.labels, **kw)
        print(
            f"board {board.dir}: scores test split {cfg.labels_fingerprint}; daily quota "
            f"{cfg.daily_quota}; size cap {cfg.max_bytes} bytes"
        )
        return 0
    if cmd == "team":
        token = board.add_team(args.name)
        print(f"team {args.name!r} registered; its token (shown once, keep it secret):")
        print(token)
        return 0
    if cmd == "submit":
        out = board.submit(
            args.pred, team=args.team, token=_tok(args), method=args.method,
            description=args.description, paper_url=args.paper_url, code_url=args.code_url,
            labels=args.labels,
        )  # fmt: skip
        if out.duplicate:
            print(f"submission {out.id}: this file was submitted before; status {out.status}")
        else:
            print(f"submission {out.id}: {out.status}")
        if out.rank is not None:
            print(f"rank {out.rank} of {len(board.ranking())}")
        if out.status == "invalid":
            print("the file is invalid and was not scored (it does not count against the quota):")
        _messages(out.messages)
        return 0 if out.status == "scored" else 1
    if cmd == "status":
        team_id = board.team(args.team).id if args.team else None
        order = board.ranking()
        rows = board.store.submissions(team_id)
        print(f"{'id':>5}  {'team':<20} {'method':<30} {'status':<9} {'day':<10} rank")
        for r in rows:
            rank = str(order.index(r.id) + 1) if r.id in order else "-"
            state = f"{r.status}{' (withdrawn)' if r.withdrawn else ''}"
            print(f"{r.id:>5}  {r.team[:20]:<20} {r.method[:30]:<30} {state:<9} {r.day:<10} {rank}")
        if args.team:
            cfg = board.config()
            day = rules.utc_day(rules.now_utc())
            used = board.store.used_today(team_id, day)
            print(
                f"team {args.team!r}: {used} of {cfg.daily_quota} submissions used on {day} (UTC)"
            )
        return 0
    if cmd == "show":
        return _show(board, args.id)
    if cmd == "rescore":
        out = board.rescore(args.id, replace=args.replace, labels=args.labels)
        if out.same:
            print(f"submission {out.id}: rescored; the same numbers in every column")
        else:
            print(f"submission {out.id}: rescored; {len(out.differences)} columns differ:")
            for k, old, new in out.differences[:30]:
                print(f"  {k}: stored {old!r}, now {new!r}")
        if out.replaced:
            print("the new numbers are stored")
        return 0 if out.same else 1
    if cmd == "withdraw":
        board.withdraw(args.id, team=args.team, token=_tok(args))
        print(f"submission {args.id}: withdrawn from the board")
        return 0
    if cmd == "rename":
        board.rename(args.id, args.method, team=args.team, token=_tok(args))
        print(f"submission {args.id}: method renamed")
        return 0
    if cmd == "render":
        from leaderboard.render import render

        for p in render(board, args.out):
            print(f"wrote {p}")
        return 0
    raise AssertionError(cmd)


def _show(board, sub_id: int) -> int:
    from leaderboard.columns import TABLES, columns_of
    from leaderboard.render import fmt

    r = board.submission(sub_id)
    team = board.store.team_by_id(r.team_id)
    rank = board.rank_of(r.id)
    print(f"submission {r.id}: team {team.name!r}, method {r.method!r}")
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
