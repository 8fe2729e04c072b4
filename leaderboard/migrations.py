"""Schema versions of the leaderboard database, as ordered migration functions.

``schema_version`` holds one row, the version the database is at. Version ``v`` is reached by
running ``MIGRATIONS[0..v-1]`` in order, each inside the caller's transaction. Each migration
declares the tables it creates as they were at that version (frozen here), so an old database is
upgraded step by step to :data:`LATEST`. A database newer than this code is refused.

- v1: settings, teams, submissions, messages.
- v2: submissions.withdrawn; results (one value per published column), reports (the scored
  report as JSON), sample_rows (per-sample metric rows).
- v3: submissions.track (the track the predictions were made on; NULL for a file refused before
  it was read, ``rotated`` for rows scored before tracks were recorded).
- v4: submissions.input_kind (``single`` or ``pair``: which public file the predictions answered;
  ``single`` for rows scored before), and the scoring queue's lease: lease_owner, lease_until
  (seconds since the epoch, UTC) and attempts (how many times a worker claimed the row).
"""

from __future__ import annotations

from collections.abc import Callable

import sqlalchemy as sa
from sqlalchemy.engine import Connection

from cartbench.errors import CartbenchError


def _v1(conn: Connection) -> None:
    md = sa.MetaData()
    sa.Table(
        "settings", md,
        sa.Column("key", sa.String(64), primary_key=True),
        sa.Column("value", sa.Text, nullable=False),
    )  # fmt: skip
    sa.Table(
        "teams", md,
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("name", sa.String(64), nullable=False, unique=True),
        sa.Column("token_hash", sa.String(64), nullable=False),
        sa.Column("created_at", sa.String(32), nullable=False),
    )  # fmt: skip
    sa.Table(
        "submissions", md,
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("team_id", sa.Integer, sa.ForeignKey("teams.id"), nullable=False),
        # NULL for a file refused before it was read (over the size cap); unique otherwise.
        sa.Column("digest", sa.String(80), unique=True),
        sa.Column("file_size", sa.BigInteger, nullable=False),
        sa.Column("method", sa.String(200), nullable=False),
        sa.Column("description", sa.Text, nullable=False),
        sa.Column("paper_url", sa.Text),
        sa.Column("code_url", sa.Text),
        sa.Column("settings", sa.Text, nullable=False),
        sa.Column("data_fingerprint", sa.String(100)),
        sa.Column("created_at", sa.String(32), nullable=False),
        sa.Column("day", sa.String(10), nullable=False),
        sa.Column("status", sa.String(16), nullable=False),
        sa.Column("status_at", sa.String(32), nullable=False),
        sa.Index("ix_submissions_team_day", "team_id", "day"),
    )  # fmt: skip
    sa.Table(
        "messages", md,
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("submission_id", sa.Integer, sa.ForeignKey("submissions.id"), nullable=False,
                  index=True),
        sa.Column("level", sa.String(16), nullable=False),
        sa.Column("field", sa.String(200), nullable=False),
        sa.Column("text", sa.Text, nullable=False),
        sa.Column("sample_id", sa.String(600)),
    )  # fmt: skip
    md.create_all(conn)


def _v2(conn: Connection) -> None:
    conn.execute(
        sa.text("ALTER TABLE submissions ADD COLUMN withdrawn BOOLEAN NOT NULL DEFAULT FALSE")
    )
    md = sa.MetaData()
    sa.Table("submissions", md, sa.Column("id", sa.Integer, primary_key=True))
    sa.Table(
        "results", md,
        sa.Column("submission_id", sa.Integer, sa.ForeignKey("submissions.id"), primary_key=True),
        sa.Column("key", sa.String(100), primary_key=True),
        sa.Column("value", sa.Float),
    )  # fmt: skip
    sa.Table(
        "reports", md,
        sa.Column("submission_id", sa.Integer, sa.ForeignKey("submissions.id"), primary_key=True),
        sa.Column("report", sa.Text, nullable=False),
        sa.Column("scored_at", sa.String(32), nullable=False),
    )  # fmt: skip
    sa.Table(
        "sample_rows", md,
        sa.Column("submission_id", sa.Integer, sa.ForeignKey("submissions.id"), primary_key=True),
        sa.Column("row", sa.Integer, primary_key=True),
        sa.Column("sample_id", sa.String(600), nullable=False),
        sa.Column("category", sa.String(64), nullable=False),
        sa.Column("metrics", sa.Text, nullable=False),
    )  # fmt: skip
    md.create_all(conn, tables=[md.tables[t] for t in ("results", "reports", "sample_rows")])


def _v3(conn: Connection) -> None:
    conn.execute(sa.text("ALTER TABLE submissions ADD COLUMN track VARCHAR(16)"))
    # Every row scored before tracks were recorded answered a full-circle-yaw split.
    conn.execute(sa.text("UPDATE submissions SET track = 'rotated' WHERE status = 'scored'"))


def _v4(conn: Connection) -> None:
    conn.execute(sa.text("ALTER TABLE submissions ADD COLUMN input_kind VARCHAR(8)"))
    conn.execute(sa.text("UPDATE submissions SET input_kind = 'single' WHERE status = 'scored'"))
    conn.execute(sa.text("ALTER TABLE submissions ADD COLUMN lease_owner VARCHAR(80)"))
    conn.execute(sa.text("ALTER TABLE submissions ADD COLUMN lease_until FLOAT"))
    conn.execute(sa.text("ALTER TABLE submissions ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0"))
    conn.execute(sa.text("CREATE INDEX ix_submissions_status ON submissions (status)"))


MIGRATIONS: tuple[Callable[[Connection], None], ...] = (_v1, _v2, _v3, _v4)
LATEST = len(MIGRATIONS)

_VERSION = sa.Table(
    "schema_version", sa.MetaData(), sa.Column("version", sa.Integer, nullable=False)
)


def current_version(conn: Connection) -> int:
    """The database's schema version; 0 for an empty database."""
    if not sa.inspect(conn).has_table("schema_version"):
        return 0
    v = conn.execute(sa.select(_VERSION.c.version)).scalar()
    return int(v or 0)


def upgrade(conn: Connection, target: int = LATEST, *, where: str = "database") -> int:
    """Run the migrations from the current version up to ``target``; returns the new version."""
    if not 0 <= target <= LATEST:
        raise CartbenchError(f"{where}: expected a schema version in 0..{LATEST}, got {target}")
    if conn.dialect.name == "postgresql":
        # Serialise concurrent first opens; released at the end of the transaction.
        conn.execute(sa.text("SELECT pg_advisory_xact_lock(7274001)"))
    version = current_version(conn)
    if version > LATEST:
        raise CartbenchError(
            f"{where}: expected leaderboard schema version at most {LATEST} (this cartbench), "
            f"got {version}: the database was written by a newer cartbench; upgrade cartbench"
        )
    if version == 0:
        _VERSION.create(conn, checkfirst=True)
        conn.execute(_VERSION.insert().values(version=0))
    for v in range(version, target):
        MIGRATIONS[v](conn)
        conn.execute(_VERSION.update().values(version=v + 1))
    return max(version, target)
