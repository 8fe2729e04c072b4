"""A board: configuration, teams, and the submit -> validate -> score -> rank flow.

A board is a directory (``files/`` holds every submitted file under its SHA-256) and a database
(:mod:`leaderboard.store`). ``Board.init`` records the private labels file (kind ``private`` or
``full``), its fingerprint, the daily quota and the size cap. ``Board.submit``:

1. authenticates the team by its token;
2. refuses a file over the size cap from its size alone (recorded as ``invalid``);
3. copies the file into storage by digest (so the scored bytes are the stored bytes) and answers
   a file seen before with the existing submission's id;
4. validates it against the inputs of the test split (ids, N, command counts, fingerprint;
   no labels); an invalid file is recorded with the validator's messages and does not count
   against the quota;
5. reserves a quota slot and records the submission as ``received`` in one transaction;
6. scores it against the private labels and stores the results (``scored``), or records the
   failure (``failed``, not counted) with a message from which the labels' path is removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from cartbench.errors import CartbenchError
from cartbench.tracks import UNRECORDED_TRACK
from leaderboard import rules
from leaderboard.columns import rank_order
from leaderboard.scoring import redact, score
from leaderboard.store import Message, Store, db_url

CHUNK = 1 << 20


@dataclass
class SubmitOutcome:
    id: int
    status: str
    duplicate: bool
    messages: list[Message] = field(default_factory=list)
    rank: int | None = None


@dataclass
class RescoreOutcome:
    id: int
    same: bool
    differences: list[tuple[str, float | None, float | None]]
    replaced: bool


@dataclass(frozen=True)
class BoardConfig:
    labels_path: Path
    labels_fingerprint: str
    daily_quota: int
    max_bytes: int
    #: The track of the board's test split; every scored row answered this track.
    track: str


def _labels_info(path: Path):
    from cartbench.data import open_split
    from cartbench.data.check import check_split

    if not path.is_file():
        raise CartbenchError("board labels: expected the private labels file, got no such file")
    with open_split(path) as d:
        if d.info.kind not in ("private", "full"):
            raise CartbenchError(
                f"board labels: expected a labels file (kind 'private' or 'full'), got kind "
                f"{d.info.kind!r}"
            )
        check_split(d)
        return d.info


class Board:
    """One leaderboard: ``board_dir`` for stored files, ``db`` a SQLAlchemy URL (see
    :func:`leaderboard.store.db_url` for the default)."""

    def __init__(self, board_dir: str | os.PathLike, db: str | None = None) -> None:
        self.dir = Path(board_dir)
        if self.dir.exists() and not self.dir.is_dir():
            raise CartbenchError(f"{self.dir}: expected a board directory, got a file")
        self.dir.mkdir(parents=True, exist_ok=True)
        self.files = self.dir / "files"
        self.files.mkdir(exist_ok=True)
        self.store = Store(db_url(self.dir, db))

    def close(self) -> None:
        self.store.close()

    # configuration ----------------------------------------------------------------------
    def init(
        self,
        labels: str | os.PathLike,
        *,
        daily_quota: int = rules.DEFAULT_DAILY_QUOTA,
        max_bytes: int = rules.DEFAULT_MAX_BYTES,
    ) -> BoardConfig:
        labels_path = Path(labels).resolve()
        info = _labels_info(labels_path)
        old = self.store.settings()
        if old.get("labels_fingerprint") not in (None, info.fingerprint):
            raise CartbenchError(
                f"board {self.dir}: expected labels of the board's test split "
                f"({old['labels_fingerprint']}), got {info.fingerprint}: a board scores one split"
            )
        self.store.set_settings(
            {
                "labels_path": str(labels_path),
                "labels_fingerprint": info.fingerprint,
                "labels_track": info.track,
                "labels_num_samples": str(info.num_samples),
                "daily_quota": str(rules.check_quota(daily_quota)),
                "max_bytes": str(rules.check_max_bytes(max_bytes)),
            }
        )
        return self.config()

    def config(self) -> BoardConfig:
        s = self.store.settings()
        if "labels_fingerprint" not in s:
            raise CartbenchError(
                f"board {self.dir}: expected a configured board, got none: run "
                "`cartbench leaderboard init --board DIR --labels test_private.h5` first"
            )
        return BoardConfig(
            Path(s["labels_path"]), s["labels_fingerprint"], int(s["daily_quota"]),
            int(s["max_bytes"]), s.get("labels_track", UNRECORDED_TRACK),
        )  # fmt: skip

    def _labels(self, cfg: BoardConfig, override: str | os.PathLike | None) -> Path:
        path = Path(override).resolve() if override is not None else cfg.labels_path
        info = _labels_info(path)
        if info.fingerprint != cfg.labels_fingerprint:
            raise CartbenchError(
                f"board labels: expected the fingerprint recorded at init "
                f"({cfg.labels_fingerprint}), got {info.fingerprint}"
            )
        return path

    # teams ------------------------------------------------------------------------------
    def add_team(self, name: str, now: datetime | None = None) -> str:
        """Register a team; returns its token (shown once; only its hash is stored)."""
        rules.check_team_name(name)
        token = rules.new_token()
        self.store.add_team(name, rules.hash_token(token), rules.iso(now or rules.now_utc()))
        return token

    def team(self, name: str):
        rules.check_team_name(name)
        row = self.store.team(name)
        if row is None:
            raise CartbenchError(f"team {name!r}: expected a registered team, got none")
        return row

    def authenticate(self, name: str, token: str | None):
        row = self.team(name)
        if not rules.token_matches(token, row.token_hash):
            raise CartbenchError(
                f"team {name!r}: expected the team's token, got a wrong or no token"
            )
        return row

    # storage ----------------------------------------------------------------------------
    def stored_path(self, digest: str) -> Path:
        hexd = digest.removeprefix("sha256:")
        if len(hexd) != 64 or any(c not in "0123456789abcdef" for c in hexd):
            raise CartbenchError(f"expected a sha256 digest, got {digest!r}")
        return self.files / f"{hexd}.h5"

    def _ingest(self, src: Path, max_bytes: int) -> tuple[str, Path, int]:
        """Copy ``src`` into storage while hashing it; refuses to copy past ``max_bytes``."""
        tmp = self.files / f".incoming-{secrets.token_hex(8)}"
        h = hashlib.sha256()
        size = 0
        try:
            with open(src, "rb") as fin, open(tmp, "wb") as fout:
                while block := fin.read(CHUNK):
                    size += len(block)
                    if size > max_bytes:
                        raise CartbenchError(
                            f"{src.name}: expected at most {max_bytes} bytes, got more "
                            "(the file grew while being read)"
                        )
                    h.update(block)
                    fout.write(block)
            digest = "sha256:" + h.hexdigest()
            os.replace(tmp, self.stored_path(digest))
        except OSError as exc:
            raise CartbenchError(f"{src}: cannot read the submitted file: {exc}") from exc
        finally:
            tmp.unlink(missing_ok=True)
        return digest, self.stored_path(digest), size

    # submit -----------------------------------------------------------------------------
    def submit(
        self,
        pred: str | os.PathLike,
        *,
        team: str,
        token: str | None,
        method: str,
        description: str | None = None,
        paper_url: str | None = None,
        code_url: str | None = None,
        labels: str | os.PathLike | None = None,
        now: datetime | None = None,
    ) -> SubmitOutcome:
        cfg = self.config()
        team_row = self.authenticate(team, token)
        fields = {
            "team_id": int(team_row.id),
            "method": rules.check_method(method),
            "description": rules.check_description(description),
            "paper_url": rules.check_url(paper_url, "paper URL"),
            "code_url": rules.check_url(code_url, "code URL"),
        }
        labels_path = self._labels(cfg, labels)
        t = now or rules.now_utc()
        fields.update(created_at=rules.iso(t), status_at=rules.iso(t), day=rules.utc_day(t))
        src = Path(pred)
        if not src.is_file():
            raise CartbenchError(f"{src}: expected a prediction file, got no such file")
        size = src.stat().st_size
        if size > cfg.max_bytes:
            msg = Message(
                "error", "file",
                f"expected at most {cfg.max_bytes} bytes, got {size} (refused before reading)",
            )  # fmt: skip
            sub_id, _ = self.store.insert_submission(
                {**fields, "digest": None, "file_size": size, "settings": "{}",
                 "data_fingerprint": None, "status": "invalid"},
                [msg], quota=None,
            )  # fmt: skip
            return SubmitOutcome(sub_id, "invalid", False, [msg])
        digest, stored, size = self._ingest(src, cfg.max_bytes)
        fields.update(digest=digest, file_size=size)
        old = self.store.by_digest(digest)
        if old is not None:
            return self._duplicate(old, team_row)

        messages, attrs, ok = self._validate(stored, labels_path)
        fields.update(attrs)
        status = "received" if ok else "invalid"
        sub_id, created = self.store.insert_submission(
            {**fields, "status": status}, messages, quota=cfg.daily_quota if ok else None
        )
        if not created:
            return self._duplicate(self.store.submission(sub_id), team_row)
        if not ok:
            return SubmitOutcome(sub_id, "invalid", False, messages)
        status = self._score(sub_id, stored, labels_path)
        return SubmitOutcome(
            sub_id, status, False, self.store.messages(sub_id),
            self.rank_of(sub_id) if status == "scored" else None,
        )  # fmt: skip

    def _duplicate(self, row, team_row) -> SubmitOutcome:
        if row.team_id != team_row.id:
            raise CartbenchError(
                f"this file was already submitted by another team (submission {row.id}); "
                "expected a file of your own"
            )
        return SubmitOutcome(
            int(row.id), row.status, True, self.store.messages(int(row.id)), self.rank_of(row.id)
        )

    def _validate(self, stored: Path, labels_path: Path) -> tuple[list[Message], dict, bool]:
        """Validator messages, the file's method settings and data fingerprint, and validity."""
        from cartbench.predictions import open_predictions, validate_against
        from cartbench.predictions.validate import DataInputs

        inputs = DataInputs.from_file(labels_path)
        # Only inputs (ids, N, command counts, fingerprint) are used; no path reaches a message.
        inputs = DataInputs(
            inputs.sample_ids, inputs.command_count, inputs.num_points, inputs.fingerprint,
            inputs.track, None,
        )
        rep = validate_against(stored, inputs)
        messages = [
            Message(m.level, m.field, redact(m.text, labels_path), m.sample_id)
            for m in rep.messages
        ]
        attrs = {"settings": "{}", "data_fingerprint": None, "track": None}
        if rep.ok:
            with open_predictions(stored) as p:
                attrs = {
                    "settings": json.dumps(p.info.settings, sort_keys=True),
                    "data_fingerprint": p.info.data_fingerprint,
                    "track": p.info.data_track,
                }
        return messages, attrs, rep.ok

    def _score(self, sub_id: int, stored: Path, labels_path: Path) -> str:
        try:
            scored = score(stored, labels_path)
        except Exception as exc:  # any failure is recorded; the author sees a redacted message
            text = redact(f"scoring failed: {type(exc).__name__}: {exc}", labels_path)
            self.store.set_status(
                sub_id, "failed", rules.iso(rules.now_utc()), [Message("error", "scoring", text)]
            )
            return "failed"
        self.store.store_results(
            sub_id, scored.columns, scored.report, scored.sample_rows, rules.iso(rules.now_utc())
        )
        return "scored"

    # after submission -------------------------------------------------------------------
    def submission(self, sub_id: int):
        row = self.store.submission(int(sub_id))
        if row is None:
            raise CartbenchError(f"submission {sub_id}: expected an existing submission, got none")
        return row

    def ranking(self) -> list[int]:
        return rank_order([(int(s.id), v) for s, v in self.store.scored()])

    def rank_of(self, sub_id: int) -> int | None:
        order = self.ranking()
        return order.index(sub_id) + 1 if sub_id in order else None

    def _owned(self, sub_id: int, team: str, token: str | None):
        team_row = self.authenticate(team, token)
        row = self.submission(sub_id)
        if row.team_id != team_row.id:
            raise CartbenchError(
                f"submission {sub_id}: expected a submission of team {team!r}, got another "
                "team's; a team can change only its own entries"
            )
        return row

    def withdraw(self, sub_id: int, *, team: str, token: str | None) -> None:
        self._owned(sub_id, team, token)
        self.store.update_submission(sub_id, withdrawn=True)

    def rename(self, sub_id: int, method: str, *, team: str, token: str | None) -> None:
        self._owned(sub_id, team, token)
        self.store.update_submission(sub_id, method=rules.check_method(method))

    def rescore(
        self, sub_id: int, *, replace: bool = False, labels: str | os.PathLike | None = None
    ) -> RescoreOutcome:
        """Score the stored file again and compare with the stored numbers (exact equality)."""
        row = self.submission(sub_id)
        if row.status not in ("received", "scored", "failed") or row.digest is None:
            raise CartbenchError(
                f"submission {sub_id}: expected a stored valid submission, got {row.status}"
            )
        labels_path = self._labels(self.config(), labels)
        stored = self.stored_path(row.digest)
        if not stored.is_file():
            raise CartbenchError(f"submission {sub_id}: its stored file is missing from storage")
        try:
            scored = score(stored, labels_path)
        except Exception as exc:
            raise CartbenchError(
                redact(f"submission {sub_id}: scoring failed: {exc}", labels_path)
            ) from None
        old = self.store.results(sub_id)
        diffs = [
            (k, old.get(k), v)
            for k, v in sorted(scored.columns.items())
            if old.get(k) != v and not (old.get(k) is None and v is None)
        ]
        diffs += [(k, old[k], None) for k in sorted(set(old) - set(scored.columns))]
        if replace:
            self.store.store_results(
                sub_id, scored.columns, scored.report, scored.sample_rows,
                rules.iso(rules.now_utc()),
            )  # fmt: skip
        return RescoreOutcome(sub_id, not diffs, diffs, replace)
