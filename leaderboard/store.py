"""The leaderboard store: teams, submissions, messages, results, in a SQL database.

SQLAlchemy Core 2.x behind one small class, so the embedded default (SQLite, one file in the
board directory) and a hosted PostgreSQL (``postgresql+psycopg://...``) run the same code. The
schema is created and upgraded by :mod:`leaderboard.migrations` when the store is opened.

Concurrency: every write runs in one transaction. On SQLite a transaction starts with
``BEGIN IMMEDIATE`` (one writer at a time, others wait ``busy_timeout``); on PostgreSQL the team's
row is locked ``FOR UPDATE``. The digest column is UNIQUE, so the same file submitted twice at
the same moment is stored once, and the quota count and the insert happen in one transaction.
Times are ISO-8601 UTC strings (``2025-01-31T12:00:00Z``); ``day`` is the UTC date.

Scoring queue: a ``received`` row waits for a worker. :meth:`Store.claim` gives the oldest one
whose lease is free or ran out to one worker (``BEGIN IMMEDIATE`` on SQLite, ``FOR UPDATE SKIP
LOCKED`` on PostgreSQL) and counts the attempt; the worker renews its lease while it scores, and
its result is stored only while it still holds the lease, so a worker that dies leaves the row to
the next one and a row is never scored twice. A SQLite database file is created 0600.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import sqlalchemy as sa
from sqlalchemy import event
from sqlalchemy.engine import Connection, Engine

from cartbench.errors import CartbenchError
from cartbench.predictions.validate import ValidationMessage as Message
from leaderboard import migrations

md = sa.MetaData()
SETTINGS = sa.Table(
    "settings", md, sa.Column("key", sa.String(64), primary_key=True), sa.Column("value", sa.Text)
)
TEAMS = sa.Table(
    "teams", md,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("name", sa.String(64)),
    sa.Column("token_hash", sa.String(64)),
    sa.Column("created_at", sa.String(32)),
)  # fmt: skip
SUBMISSIONS = sa.Table(
    "submissions", md,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("team_id", sa.Integer),
    sa.Column("digest", sa.String(80)),
    sa.Column("file_size", sa.BigInteger),
    sa.Column("method", sa.String(200)),
    sa.Column("description", sa.Text),
    sa.Column("paper_url", sa.Text),
    sa.Column("code_url", sa.Text),
    sa.Column("settings", sa.Text),
    sa.Column("data_fingerprint", sa.String(100)),
    sa.Column("created_at", sa.String(32)),
    sa.Column("day", sa.String(10)),
    sa.Column("status", sa.String(16)),
    sa.Column("status_at", sa.String(32)),
    sa.Column("withdrawn", sa.Boolean),
    sa.Column("track", sa.String(16)),
    sa.Column("input_kind", sa.String(8)),
    sa.Column("lease_owner", sa.String(80)),
    sa.Column("lease_until", sa.Float),
    sa.Column("attempts", sa.Integer),
)  # fmt: skip
MESSAGES = sa.Table(
    "messages", md,
    sa.Column("id", sa.Integer, primary_key=True),
    sa.Column("submission_id", sa.Integer),
    sa.Column("level", sa.String(16)),
    sa.Column("field", sa.String(200)),
    sa.Column("text", sa.Text),
    sa.Column("sample_id", sa.String(600)),
)  # fmt: skip
RESULTS = sa.Table(
    "results", md,
    sa.Column("submission_id", sa.Integer, primary_key=True),
    sa.Column("key", sa.String(100), primary_key=True),
    sa.Column("value", sa.Float),
)  # fmt: skip
REPORTS = sa.Table(
    "reports", md,
    sa.Column("submission_id", sa.Integer, primary_key=True),
    sa.Column("report", sa.Text),
    sa.Column("scored_at", sa.String(32)),
)  # fmt: skip
SAMPLE_ROWS = sa.Table(
    "sample_rows", md,
    sa.Column("submission_id", sa.Integer, primary_key=True),
    sa.Column("row", sa.Integer, primary_key=True),
    sa.Column("sample_id", sa.String(600)),
    sa.Column("category", sa.String(64)),
    sa.Column("metrics", sa.Text),
)  # fmt: skip

#: Statuses; ``invalid`` and ``failed`` never count against the daily quota.
STATUSES = ("received", "invalid", "scored", "failed")
COUNTED = ("received", "scored")
ENV_DB = "CARTBENCH_LEADERBOARD_DB"


class QuotaExceeded(CartbenchError):
    pass


def db_url(board: str | os.PathLike, url: str | None = None) -> str:
    """``url``, else $CARTBENCH_LEADERBOARD_DB, else ``<board>/leaderboard.sqlite``."""
    url = url or os.environ.get(ENV_DB)
    if url:
        return url
    return f"sqlite:///{(Path(board) / 'leaderboard.sqlite').resolve()}"


def _private_sqlite_file(engine: Engine) -> None:
    """Create a SQLite database file readable by its owner only (0600) before SQLite opens it;
    SQLite gives its journal files the database file's permissions."""
    name = engine.url.database
    if not name or name == ":memory:" or name.startswith("file:"):
        return
    path = Path(name)
    try:
        os.close(os.open(path, os.O_CREAT | os.O_WRONLY, 0o600))
        os.chmod(path, 0o600)
    except OSError as exc:
        raise CartbenchError(f"leaderboard database {path}: cannot create: {exc}") from exc


def _sqlite_setup(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _connect(dbapi_conn, _record):
        dbapi_conn.isolation_level = None  # we issue BEGIN ourselves
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=30000")
        cur.close()

    @event.listens_for(engine, "begin")
    def _begin(conn):
        conn.exec_driver_sql("BEGIN IMMEDIATE")


class Store:
    """One leaderboard database; opening it creates or upgrades the schema."""

    def __init__(self, url: str) -> None:
        self.url = url
        try:
            self.engine = sa.create_engine(url, future=True)
        except (sa.exc.ArgumentError, ImportError) as exc:
            raise CartbenchError(f"leaderboard database: cannot use URL {url!r}: {exc}") from exc
        self.dialect = self.engine.dialect.name
        if self.dialect == "sqlite":
            _private_sqlite_file(self.engine)
            _sqlite_setup(self.engine)
        self.where = f"leaderboard database {self.engine.url.render_as_string(hide_password=True)}"
        try:
            with self.engine.begin() as conn:
                self.version = migrations.upgrade(conn, where=self.where)
        except (sa.exc.OperationalError, sa.exc.InterfaceError) as exc:
            raise CartbenchError(f"{self.where}: cannot open: {exc.orig}") from exc

    def close(self) -> None:
        self.engine.dispose()

    def _lock_team(self, conn: Connection, team_id: int) -> None:
        conn.execute(sa.select(TEAMS.c.id).where(TEAMS.c.id == team_id).with_for_update())

    # settings ---------------------------------------------------------------------------
    def settings(self) -> dict[str, str]:
        with self.engine.connect() as conn:
            return {r.key: r.value for r in conn.execute(sa.select(SETTINGS))}

    def set_settings(self, values: dict[str, str]) -> None:
        with self.engine.begin() as conn:
            for k, v in sorted(values.items()):
                conn.execute(SETTINGS.delete().where(SETTINGS.c.key == k))
                conn.execute(SETTINGS.insert().values(key=k, value=str(v)))

    # teams ------------------------------------------------------------------------------
    def add_team(self, name: str, token_hash: str, now: str) -> int:
        try:
            with self.engine.begin() as conn:
                r = conn.execute(
                    TEAMS.insert().values(name=name, token_hash=token_hash, created_at=now)
                )
                return int(r.inserted_primary_key[0])
        except sa.exc.IntegrityError as exc:
            raise CartbenchError(
                f"team {name!r}: expected a new team name, got one that exists"
            ) from exc

    def team(self, name: str):
        with self.engine.connect() as conn:
            return conn.execute(sa.select(TEAMS).where(TEAMS.c.name == name)).first()

    def team_by_token_hash(self, token_hash: str):
        with self.engine.connect() as conn:
            return conn.execute(sa.select(TEAMS).where(TEAMS.c.token_hash == token_hash)).first()

    def team_by_id(self, team_id: int):
        with self.engine.connect() as conn:
            return conn.execute(sa.select(TEAMS).where(TEAMS.c.id == team_id)).first()

    # submissions ------------------------------------------------------------------------
    def by_digest(self, digest: str):
        with self.engine.connect() as conn:
            return conn.execute(
                sa.select(SUBMISSIONS).where(SUBMISSIONS.c.digest == digest)
            ).first()

    def submission(self, sub_id: int):
        with self.engine.connect() as conn:
            return conn.execute(sa.select(SUBMISSIONS).where(SUBMISSIONS.c.id == sub_id)).first()

    def submissions(self, team_id: int | None = None) -> list:
        q = sa.select(SUBMISSIONS, TEAMS.c.name.label("team")).join(
            TEAMS, TEAMS.c.id == SUBMISSIONS.c.team_id
        )
        if team_id is not None:
            q = q.where(SUBMISSIONS.c.team_id == team_id)
        with self.engine.connect() as conn:
            return list(conn.execute(q.order_by(SUBMISSIONS.c.id)))

    def used_today(self, team_id: int, day: str, conn: Connection | None = None) -> int:
        q = sa.select(sa.func.count()).where(
            SUBMISSIONS.c.team_id == team_id,
            SUBMISSIONS.c.day == day,
            SUBMISSIONS.c.status.in_(COUNTED),
        )
        if conn is not None:
            return int(conn.execute(q).scalar())
        with self.engine.connect() as c:
            return int(c.execute(q).scalar())

    def insert_submission(
        self, fields: dict, messages: list[Message], *, quota: int | None
    ) -> tuple[int, bool]:
        """Insert one submission row and its messages in one transaction.

        Returns ``(id, created)``; ``created`` is False when a submission with the same digest
        exists (its id is returned). ``quota``: when given, the row counts against the team's
        daily quota and :class:`QuotaExceeded` is raised if the team has used it up.
        """
        digest = fields.get("digest")
        try:
            with self.engine.begin() as conn:
                self._lock_team(conn, fields["team_id"])
                if digest is not None:
                    old = conn.execute(
                        sa.select(SUBMISSIONS.c.id).where(SUBMISSIONS.c.digest == digest)
                    ).scalar()
                    if old is not None:
                        return int(old), False
                if quota is not None:
                    used = self.used_today(fields["team_id"], fields["day"], conn)
                    if used >= quota:
                        raise QuotaExceeded(
                            f"team quota: expected at most {quota} counted submissions on "
                            f"{fields['day']} (UTC), got {used} already; try again tomorrow (UTC)"
                        )
                r = conn.execute(
                    SUBMISSIONS.insert().values(withdrawn=False, attempts=0, **fields)
                )
                sub_id = int(r.inserted_primary_key[0])
                self._add_messages(conn, sub_id, messages)
                return sub_id, True
        except sa.exc.IntegrityError:
            # Another writer inserted the same digest between our check and insert (PostgreSQL).
            row = self.by_digest(digest) if digest is not None else None
            if row is None:
                raise
            return int(row.id), False

    def _add_messages(self, conn: Connection, sub_id: int, messages: list[Message]) -> None:
        if messages:
            conn.execute(
                MESSAGES.insert(),
                [
                    {"submission_id": sub_id, "level": m.level, "field": m.field[:200],
                     "text": m.text, "sample_id": m.sample_id}
                    for m in messages
                ],
            )  # fmt: skip

    def _holds_lease(self, conn: Connection, sub_id: int, owner: str | None) -> bool:
        """True when ``owner`` is None (an operator's change) or still holds the row's lease."""
        q = sa.select(SUBMISSIONS.c.status, SUBMISSIONS.c.lease_owner).where(
            SUBMISSIONS.c.id == sub_id
        )
        if self.dialect != "sqlite":
            q = q.with_for_update()
        row = conn.execute(q).first()
        if row is None:
            return False
        return owner is None or (row.status == "received" and row.lease_owner == owner)

    def set_status(
        self,
        sub_id: int,
        status: str,
        now: str,
        messages: list[Message] = (),
        *,
        owner: str | None = None,
    ) -> bool:
        """Set the status (and add messages); with ``owner``, only while it holds the lease.
        Returns whether the row was changed."""
        if status not in STATUSES:
            raise CartbenchError(f"expected a status in {STATUSES}, got {status!r}")
        with self.engine.begin() as conn:
            if not self._holds_lease(conn, sub_id, owner):
                return False
            conn.execute(
                SUBMISSIONS.update()
                .where(SUBMISSIONS.c.id == sub_id)
                .values(status=status, status_at=now, lease_owner=None, lease_until=None)
            )
            self._add_messages(conn, sub_id, list(messages))
            return True

    def store_results(
        self,
        sub_id: int,
        columns: dict[str, float | None],
        report: dict,
        sample_rows: list[dict],
        now: str,
        *,
        owner: str | None = None,
    ) -> bool:
        """Replace the results of a submission and mark it scored, in one transaction.

        With ``owner`` (a worker), nothing is written unless that worker still holds the row's
        lease: a worker whose lease ran out and was given to another never stores a second
        result. Returns whether the results were stored.
        """
        with self.engine.begin() as conn:
            if not self._holds_lease(conn, sub_id, owner):
                return False
            for t in (RESULTS, REPORTS, SAMPLE_ROWS):
                conn.execute(t.delete().where(t.c.submission_id == sub_id))
            conn.execute(
                RESULTS.insert(),
                [
                    {"submission_id": sub_id, "key": k, "value": v}
                    for k, v in sorted(columns.items())
                ],
            )
            conn.execute(
                REPORTS.insert().values(
                    submission_id=sub_id,
                    report=json.dumps(report, sort_keys=True, allow_nan=False),
                    scored_at=now,
                )
            )
            if sample_rows:
                conn.execute(
                    SAMPLE_ROWS.insert(),
                    [
                        {"submission_id": sub_id, "row": i, "sample_id": r["sample_id"],
                         "category": r["category"],
                         "metrics": json.dumps(r["metrics"], sort_keys=True, allow_nan=False)}
                        for i, r in enumerate(sample_rows)
                    ],
                )  # fmt: skip
            conn.execute(
                SUBMISSIONS.update()
                .where(SUBMISSIONS.c.id == sub_id)
                .values(status="scored", status_at=now, lease_owner=None, lease_until=None)
            )
            return True

    # the scoring queue -------------------------------------------------------------------
    def claim(
        self,
        owner: str,
        now: float,
        lease_s: float,
        *,
        sub_id: int | None = None,
        max_attempts: int | None = None,
    ):
        """Take the oldest ``received`` submission whose lease is free or ran out (or ``sub_id``
        only) for ``owner`` until ``now + lease_s`` (seconds since the epoch); returns the row as
        claimed, or None. A row claimed ``max_attempts`` times already is marked ``failed``
        instead (a file that kills every worker must not hold the queue)."""
        free = sa.or_(SUBMISSIONS.c.lease_until.is_(None), SUBMISSIONS.c.lease_until < now)
        while True:
            with self.engine.begin() as conn:
                q = sa.select(SUBMISSIONS.c.id, SUBMISSIONS.c.attempts).where(
                    SUBMISSIONS.c.status == "received", free
                )
                if sub_id is not None:
                    q = q.where(SUBMISSIONS.c.id == sub_id)
                q = q.order_by(SUBMISSIONS.c.id).limit(1)
                if self.dialect != "sqlite":
                    q = q.with_for_update(skip_locked=True)
                row = conn.execute(q).first()
                if row is None:
                    return None
                attempts = int(row.attempts or 0)
                if max_attempts is not None and attempts >= max_attempts:
                    conn.execute(
                        SUBMISSIONS.update()
                        .where(SUBMISSIONS.c.id == row.id)
                        .values(status="failed", lease_owner=None, lease_until=None)
                    )
                    self._add_messages(conn, int(row.id), [Message(
                        "error", "scoring",
                        f"scoring stopped: expected a result within {max_attempts} attempts, "
                        f"got a scorer that stopped {attempts} times",
                    )])  # fmt: skip
                    continue
                conn.execute(
                    SUBMISSIONS.update()
                    .where(SUBMISSIONS.c.id == row.id)
                    .values(lease_owner=owner, lease_until=now + lease_s, attempts=attempts + 1)
                )
                return conn.execute(
                    sa.select(SUBMISSIONS).where(SUBMISSIONS.c.id == row.id)
                ).first()

    def renew(self, sub_id: int, owner: str, until: float) -> bool:
        """Extend ``owner``'s lease on ``sub_id``; False when the lease is no longer its own."""
        with self.engine.begin() as conn:
            r = conn.execute(
                SUBMISSIONS.update()
                .where(
                    SUBMISSIONS.c.id == sub_id,
                    SUBMISSIONS.c.lease_owner == owner,
                    SUBMISSIONS.c.status == "received",
                )
                .values(lease_until=until)
            )
            return r.rowcount == 1

    def queued(self) -> int:
        """Submissions waiting for a score (``received``)."""
        with self.engine.connect() as conn:
            return int(
                conn.execute(
                    sa.select(sa.func.count()).where(SUBMISSIONS.c.status == "received")
                ).scalar()
            )

    def update_submission(self, sub_id: int, **values) -> None:
        allowed = {"method", "withdrawn"}
        if not set(values) <= allowed:
            raise CartbenchError(f"expected fields in {sorted(allowed)}, got {sorted(values)}")
        with self.engine.begin() as conn:
            conn.execute(SUBMISSIONS.update().where(SUBMISSIONS.c.id == sub_id).values(**values))

    def messages(self, sub_id: int) -> list[Message]:
        with self.engine.connect() as conn:
            rows = conn.execute(
                sa.select(MESSAGES)
                .where(MESSAGES.c.submission_id == sub_id)
                .order_by(MESSAGES.c.id)
            )
            return [Message(r.level, r.field, r.text, r.sample_id) for r in rows]

    def results(self, sub_id: int) -> dict[str, float | None]:
        with self.engine.connect() as conn:
            rows = conn.execute(sa.select(RESULTS).where(RESULTS.c.submission_id == sub_id))
            return {r.key: r.value for r in rows}

    def report(self, sub_id: int) -> dict | None:
        with self.engine.connect() as conn:
            text = conn.execute(
                sa.select(REPORTS.c.report).where(REPORTS.c.submission_id == sub_id)
            ).scalar()
        return None if text is None else json.loads(text)

    def sample_rows(self, sub_id: int) -> list[dict]:
        with self.engine.connect() as conn:
            rows = conn.execute(
                sa.select(SAMPLE_ROWS)
                .where(SAMPLE_ROWS.c.submission_id == sub_id)
                .order_by(SAMPLE_ROWS.c.row)
            )
            return [
                {"sample_id": r.sample_id, "category": r.category, "metrics": json.loads(r.metrics)}
                for r in rows
            ]

    def scored(self) -> list[tuple]:
        """(submission row with team name, {column key: value}) for every scored, not withdrawn
        submission, in id order."""
        q = (
            sa.select(SUBMISSIONS, TEAMS.c.name.label("team"))
            .join(TEAMS, TEAMS.c.id == SUBMISSIONS.c.team_id)
            .where(SUBMISSIONS.c.status == "scored", SUBMISSIONS.c.withdrawn.is_(False))
            .order_by(SUBMISSIONS.c.id)
        )
        with self.engine.connect() as conn:
            subs = list(conn.execute(q))
            vals: dict[int, dict] = {s.id: {} for s in subs}
            if subs:
                for r in conn.execute(
                    sa.select(RESULTS).where(RESULTS.c.submission_id.in_(list(vals)))
                ):
                    vals[r.submission_id][r.key] = r.value
        return [(s, vals[s.id]) for s in subs]
