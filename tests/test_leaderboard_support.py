"""Support for the leaderboard tests (no tests here): a tiny test split generated with a
secret-style sample seed, noisy predictions, and the ``db_url`` fixture (SQLite and PostgreSQL)."""

from __future__ import annotations

import os
import secrets
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from cartbench.data import open_split
from cartbench.predictions import CommandPrediction, PredictionWriter

#: A sample seed a board accepts (>= 2**31); fixed so the tests are deterministic.
SECRET_SEED = 2**62 + 20251

@dataclass(frozen=True)
class Split:
    full: Path
    public: Path
    private: Path


def make_split(out: Path, seed: int = SECRET_SEED) -> Split:
    from generators.config import preset
    from generators.pipeline import generate

    cfg = preset("demo").replace(
        categories=("cabinet", "storage"),
        samples={"train": 2, "val": 2, "test": 4},
        library_per_category=3,
        seed=seed,
    )
    generate(cfg, out, progress=False)
    return Split(out / "test.h5", out / "test_public.h5", out / "test_private.h5")


def write_pred(
    full: Path,
    out: Path,
    *,
    seed: int = 0,
    noise: float = 0.05,
    method: str = "noisy",
    fingerprint: str | None = None,
) -> Path:
    """Labels of ``full`` (a full or private file) plus Gaussian noise (std ``noise`` on axis
    components, pivots and motions); the predictions answer ``full``'s fingerprint."""
    rng = np.random.default_rng(seed)
    with open_split(full) as d:
        info = d.info
        if fingerprint is not None:
            info = type("Info", (), {"fingerprint": fingerprint, "num_points": info.num_points,
                                     "split": info.split, "track": info.track})()  # fmt: skip
        with PredictionWriter(out, info, method=method, settings={"seed": seed}) as w:
            for s in d:
                cmds = []
                for c in s.commands:
                    axis = np.asarray(c.axis, float) + rng.normal(0, noise, 3)
                    pivot = None
                    if c.pivot is not None and np.isfinite(c.pivot).all():
                        pivot = np.asarray(c.pivot, float) + rng.normal(0, noise, 3)
                    motion = c.motion + rng.normal(0, noise)
                    cmds.append(CommandPrediction(c.joint_type, axis, pivot, motion))
                w.add(s.sample_id, s.labels.point_part, cmds)
    return out


# databases -------------------------------------------------------------------------------
#: A PostgreSQL server the tests may create databases on (an admin URL); .ci/run starts one.
ENV_POSTGRES = "CARTBENCH_TEST_POSTGRES_URL"
DEFAULT_POSTGRES = "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
DATABASES = ("sqlite", "postgresql")


def _postgres_admin() -> tuple[str | None, str]:
    """(admin URL, "") when a server answers, else (None, why not)."""
    import sqlalchemy as sa

    url = os.environ.get(ENV_POSTGRES, DEFAULT_POSTGRES)
    try:
        eng = sa.create_engine(url, connect_args={"connect_timeout": 3})
        with eng.connect() as c:
            c.execute(sa.text("SELECT 1"))
        eng.dispose()
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return None, f"no PostgreSQL server reachable at {url} ({first}); set {ENV_POSTGRES}"
    return url, ""


@contextmanager
def database(kind: str, tmp: Path):
    """A fresh, empty database URL of ``kind``: a SQLite file in ``tmp``, or a new database on
    the PostgreSQL server (dropped afterwards). Skips PostgreSQL, with the reason, when no server
    is reachable; in CI (``CI=true``) that is a failure, since .ci/run starts one."""
    import sqlalchemy as sa

    if kind == "sqlite":
        yield f"sqlite:///{tmp / 'board.sqlite'}"
        return
    admin, why = _postgres_admin()
    if admin is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must run the PostgreSQL tests: {why}")
        pytest.skip(why)
    name = f"cb_test_{secrets.token_hex(6)}"
    eng = sa.create_engine(admin, isolation_level="AUTOCOMMIT")
    with eng.connect() as c:
        c.execute(sa.text(f"CREATE DATABASE {name}"))
    try:
        yield sa.engine.make_url(admin).set(database=name).render_as_string(hide_password=False)
    finally:
        _drop_database(eng, name)
        eng.dispose()


def _drop_database(eng, name: str, tries: int = 10) -> None:
    """Drop the test database ``name``. An autovacuum worker on it can make ``WITH (FORCE)``
    fail for a role without ``pg_signal_backend`` (.ci/run grants it); such a worker leaves
    within moments, so the drop is tried again."""
    import sqlalchemy as sa

    for attempt in range(tries):
        try:
            with eng.connect() as c:
                c.execute(sa.text(f"DROP DATABASE IF EXISTS {name} WITH (FORCE)"))
            return
        except sa.exc.DBAPIError:
            if attempt == tries - 1:
                raise
            time.sleep(0.5)


@pytest.fixture(params=DATABASES)
def db_url(request, tmp_path):
    """Each test that uses it runs on SQLite and on PostgreSQL."""
    with database(request.param, tmp_path) as url:
        yield url
