"""A board: configuration (operator), teams, and the submit -> validate -> queue -> score flow.

Roles. The **operator** owns the board directory (0700; database and files 0600) and its admin
token (printed once by ``init``, stored as SHA-256): only the operator registers teams, changes
the quota or size cap and rescores. A board is configured once; ``init`` on a configured board is
refused. A **team** holds its own token: it submits, reads its own submissions' status and
messages, and withdraws or renames its own entries. No team-side call names a labels file: the
board scores with its own hidden split (:mod:`leaderboard.hidden`).

``Board.submit`` (a file on this machine) and ``Board.accept_upload`` (a file streamed in by the
HTTP service under the size cap):

1. authenticate the team by its token;
2. refuse a file over the size cap before reading it (recorded as ``invalid``);
3. store the file by digest (the scored bytes are the stored bytes); a file seen before is
   answered with the existing submission's id;
4. validate it against the inputs of the public file it answers, told apart by its data
   fingerprint: ``single`` (no after-cloud) or ``pair``; an invalid file is recorded with the
   validator's messages, its file removed, and it does not count against the quota;
5. reserve a quota slot and queue the submission as ``received`` in one transaction;
6. a worker (:mod:`leaderboard.worker`; or ``submit`` itself, unless told not to) claims it,
   scores it against the private labels of its input kind and stores the results (``scored``),
   or records the failure (``failed``, not counted, file removed) with a message from which the
   labels' path is removed.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from cartbench.errors import CartbenchError
from leaderboard import rules
from leaderboard.columns import rank_order
from leaderboard.hidden import (
    INPUT_KINDS,
    PUBLIC_NAMES,
    BoardFiles,
    build_hidden_split,
    make_private_dir,
)
from leaderboard.scoring import redact, score
from leaderboard.store import COUNTED, Message, QuotaExceeded, Store, db_url

CHUNK = 1 << 20
#: Seconds a worker's claim on a submission lasts unless renewed (renewed every third of it).
DEFAULT_LEASE_S = 60.0
#: Claims of one submission before it is marked failed (a file that stops every scorer).
MAX_ATTEMPTS = 3


@dataclass
class SubmitOutcome:
    id: int
    status: str
    duplicate: bool
    messages: list[Message] = field(default_factory=list)
    rank: int | None = None
    input_kind: str | None = None


@dataclass
class RescoreOutcome:
    id: int
    same: bool
    differences: list[tuple[str, float | None, float | None]]
    replaced: bool


@dataclass(frozen=True)
class BoardConfig(BoardFiles):
    """A configured board: its test files and the operator's limits (submissions per team
    and UTC day, file size cap in bytes)."""

    daily_quota: int
    max_bytes: int


class _LeaseKeeper:
    """Renews a worker's lease on one submission every third of the lease while it scores."""

    def __init__(self, store: Store, sub_id: int, owner: str, lease_s: float) -> None:
        self.store, self.sub_id, self.owner, self.lease_s = store, sub_id, owner, lease_s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(self.lease_s / 3):
            if not self.store.renew(self.sub_id, self.owner, time.time() + self.lease_s):
                return

    def __enter__(self) -> _LeaseKeeper:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


class Board:
    """One leaderboard: ``board_dir`` for stored files and the hidden split, ``db`` a SQLAlchemy
    URL (see :func:`leaderboard.store.db_url` for the default)."""

    def __init__(self, board_dir: str | os.PathLike, db: str | None = None) -> None:
        self.dir = Path(board_dir)
        if self.dir.exists() and not self.dir.is_dir():
            raise CartbenchError(f"{self.dir}: expected a board directory, got a file")
        try:
            make_private_dir(self.dir)
            self.files = self.dir / "files"
            make_private_dir(self.files)
        except OSError as exc:
            raise CartbenchError(f"{self.dir}: cannot use as the board directory: {exc}") from exc
        self.store = Store(db_url(self.dir, db))
        self._inputs: dict = {}

    def close(self) -> None:
        self.store.close()

    # configuration (operator) -------------------------------------------------------------
    def configured(self) -> bool:
        return "fingerprint_pair" in self.store.settings()

    def _refuse_labels_file_board(self, s: dict[str, str]) -> None:
        if "labels_fingerprint" in s and "fingerprint_pair" not in s:
            raise CartbenchError(
                f"board {self.dir}: expected a board with its own hidden split, got one configured "
                "with a labels file by an older cartbench (its labels may be rebuilt from a "
                "preset's public seed, and it has no admin token): start a new board in another "
                "folder with `cartbench leaderboard init --board DIR`"
            )

    def check_new(self) -> None:
        """Refuse to configure a board twice (the labels and quota are set once, at init)."""
        self._refuse_labels_file_board(self.store.settings())
        if self.configured():
            cfg = self.config()
            raise CartbenchError(
                f"board {self.dir}: expected a new board, got one configured already (test split "
                f"{cfg.fingerprints['single']}): a board scores one split for good; change the "
                "quota or size cap with `cartbench leaderboard config` and the admin token, or "
                "start a new board in another folder"
            )

    def init(
        self,
        split: str | os.PathLike,
        *,
        daily_quota: int = rules.DEFAULT_DAILY_QUOTA,
        max_bytes: int = rules.DEFAULT_MAX_BYTES,
    ) -> tuple[BoardConfig, str]:
        """Configure a new board from a full test split generated with a secret seed; returns
        the configuration and the admin token (shown once; only its hash is stored)."""
        self.check_new()
        rules.check_quota(daily_quota)
        rules.check_max_bytes(max_bytes)
        hidden = build_hidden_split(split, self.dir)
        admin = rules.new_token()
        values = {
            "admin_token_hash": rules.hash_token(admin),
            "track": hidden.track,
            "num_samples": str(hidden.num_samples),
            "daily_quota": str(daily_quota),
            "max_bytes": str(max_bytes),
        }
        for kind in INPUT_KINDS:
            values[f"fingerprint_{kind}"] = hidden.fingerprints[kind]
            values[f"labels_{kind}"] = hidden.labels[kind].relative_to(self.dir).as_posix()
            values[f"public_{kind}"] = hidden.public[kind].relative_to(self.dir).as_posix()
        self.store.set_settings(values)
        return self.config(), admin

    def config(self) -> BoardConfig:
        s = self.store.settings()
        self._refuse_labels_file_board(s)
        if "fingerprint_pair" not in s:
            raise CartbenchError(
                f"board {self.dir}: expected a configured board, got none: run "
                "`cartbench leaderboard init --board DIR` first"
            )
        return BoardConfig(
            fingerprints={k: s[f"fingerprint_{k}"] for k in INPUT_KINDS},
            labels={k: self.dir / s[f"labels_{k}"] for k in INPUT_KINDS},
            public={k: self.dir / s[f"public_{k}"] for k in INPUT_KINDS},
            daily_quota=int(s["daily_quota"]),
            max_bytes=int(s["max_bytes"]),
            track=s["track"],
            num_samples=int(s["num_samples"]),
        )

    def require_admin(self, token: str | None) -> None:
        h = self.store.settings().get("admin_token_hash")
        if h is None or not rules.token_matches(token, h):
            raise rules.BadToken(
                f"board {self.dir}: expected the board's admin token (printed once by "
                "`cartbench leaderboard init`), got a wrong or no token: only the operator "
                "registers teams, changes settings and rescores"
            )

    def configure(
        self,
        *,
        admin_token: str | None,
        daily_quota: int | None = None,
        max_bytes: int | None = None,
    ) -> BoardConfig:
        """Change the daily quota and/or the size cap (operator)."""
        self.require_admin(admin_token)
        self.config()
        values = {}
        if daily_quota is not None:
            values["daily_quota"] = str(rules.check_quota(daily_quota))
        if max_bytes is not None:
            values["max_bytes"] = str(rules.check_max_bytes(max_bytes))
        self.store.set_settings(values)
        return self.config()

    # teams --------------------------------------------------------------------------------
    def add_team(self, name: str, *, admin_token: str | None, now: datetime | None = None) -> str:
        """Register a team (operator); returns its token (shown once; only its hash is stored)."""
        self.require_admin(admin_token)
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
            raise rules.BadToken(
                f"team {name!r}: expected the team's token, got a wrong or no token"
            )
        return row

    def team_of_token(self, token: str | None):
        """The team whose token this is (the HTTP service knows a team by its token alone)."""
        row = None
        if token and token.startswith(rules.TOKEN_PREFIX):
            row = self.store.team_by_token_hash(rules.hash_token(token))
        if row is None:
            raise rules.BadToken("expected a registered team's token, got a wrong or no token")
        return row

    # storage ------------------------------------------------------------------------------
    def stored_path(self, digest: str) -> Path:
        hexd = digest.removeprefix("sha256:")
        if len(hexd) != 64 or any(c not in "0123456789abcdef" for c in hexd):
            raise CartbenchError(f"expected a sha256 digest, got {digest!r}")
        return self.files / f"{hexd}.h5"

    def incoming(self) -> tuple[Path, int]:
        """A new private (0600) temporary file in storage: ``(path, open file descriptor)``."""
        tmp = self.files / f".incoming-{secrets.token_hex(8)}"
        return tmp, os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)

    def _ingest(self, src: Path, max_bytes: int) -> tuple[str, Path, int]:
        """Copy ``src`` into storage while hashing it; refuses to copy past ``max_bytes``."""
        h = hashlib.sha256()
        size = 0
        tmp = None
        try:
            tmp, fd = self.incoming()
            with open(src, "rb") as fin, os.fdopen(fd, "wb") as fout:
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
            if tmp is not None:
                tmp.unlink(missing_ok=True)
        return digest, self.stored_path(digest), size

    def _discard_unscored(self, digest: str | None) -> None:
        """Remove a stored file unless a queued or scored submission holds it."""
        if digest is None:
            return
        row = self.store.by_digest(digest)
        if row is None or row.status not in COUNTED:
            self.stored_path(digest).unlink(missing_ok=True)

    # submit -------------------------------------------------------------------------------
    def _fields(self, team_row, method, description, paper_url, code_url, now) -> dict:
        t = now or rules.now_utc()
        return {
            "team_id": int(team_row.id),
            "method": rules.check_method(method),
            "description": rules.check_description(description),
            "paper_url": rules.check_url(paper_url, "paper URL"),
            "code_url": rules.check_url(code_url, "code URL"),
            "created_at": rules.iso(t),
            "status_at": rules.iso(t),
            "day": rules.utc_day(t),
        }

    def _oversize(self, fields: dict, size: int, cfg: BoardConfig, when: str) -> SubmitOutcome:
        msg = Message("error", "file", f"expected at most {cfg.max_bytes} bytes, got {size} {when}")
        sub_id, _ = self.store.insert_submission(
            {**fields, "digest": None, "file_size": size, "settings": "{}",
             "data_fingerprint": None, "status": "invalid"},
            [msg], quota=None,
        )  # fmt: skip
        return SubmitOutcome(sub_id, "invalid", False, [msg])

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
        now: datetime | None = None,
        score_now: bool = True,
    ) -> SubmitOutcome:
        """Submit a file on this machine; with ``score_now`` it is scored before returning
        (else a worker scores it)."""
        cfg = self.config()
        team_row = self.authenticate(team, token)
        fields = self._fields(team_row, method, description, paper_url, code_url, now)
        src = Path(pred)
        if not src.is_file():
            raise CartbenchError(f"{src}: expected a prediction file, got no such file")
        size = src.stat().st_size
        if size > cfg.max_bytes:
            return self._oversize(fields, size, cfg, "(refused before reading)")
        digest, stored, size = self._ingest(src, cfg.max_bytes)
        return self._accept(cfg, team_row, fields, digest, stored, size, score_now)

    def refuse_oversize_upload(
        self, *, team_row, method: str, size: int, when: str, now: datetime | None = None,
        description: str | None = None, paper_url: str | None = None,
        code_url: str | None = None,
    ) -> SubmitOutcome:  # fmt: skip
        """Record an upload cut off at the size cap (nothing of it is kept)."""
        fields = self._fields(team_row, method, description, paper_url, code_url, now)
        return self._oversize(fields, size, self.config(), when)

    def accept_upload(
        self,
        tmp: Path,
        digest: str,
        size: int,
        *,
        team_row,
        method: str,
        description: str | None = None,
        paper_url: str | None = None,
        code_url: str | None = None,
        now: datetime | None = None,
    ) -> SubmitOutcome:
        """Queue a file the HTTP service streamed into ``tmp`` (from :meth:`incoming`) under
        the size cap, with its SHA-256 ``digest``; a worker scores it."""
        cfg = self.config()
        try:
            fields = self._fields(team_row, method, description, paper_url, code_url, now)
        except CartbenchError:
            tmp.unlink(missing_ok=True)
            raise
        stored = self.stored_path(digest)
        os.replace(tmp, stored)
        return self._accept(cfg, team_row, fields, digest, stored, size, score_now=False)

    def _accept(self, cfg, team_row, fields, digest, stored, size, score_now) -> SubmitOutcome:
        fields.update(digest=digest, file_size=size)
        old = self.store.by_digest(digest)
        if old is not None:
            return self._duplicate(old, team_row)
        messages, attrs, ok = self._validate(stored, cfg)
        fields.update(attrs)
        status = "received" if ok else "invalid"
        try:
            sub_id, created = self.store.insert_submission(
                {**fields, "status": status}, messages, quota=cfg.daily_quota if ok else None
            )
        except QuotaExceeded:
            self._discard_unscored(digest)
            raise
        if not created:
            return self._duplicate(self.store.submission(sub_id), team_row)
        kind = attrs.get("input_kind")
        if not ok:
            self._discard_unscored(digest)
            return SubmitOutcome(sub_id, "invalid", False, messages, input_kind=kind)
        if score_now:
            owner = f"submit-{os.getpid()}-{secrets.token_hex(4)}"
            row = self.store.claim(owner, time.time(), DEFAULT_LEASE_S, sub_id=sub_id)
            if row is not None:
                self.score_claimed(row, owner)
        row = self.submission(sub_id)
        return SubmitOutcome(
            sub_id, row.status, False, self.store.messages(sub_id),
            self.rank_of(sub_id) if row.status == "scored" else None, kind,
        )  # fmt: skip

    def _duplicate(self, row, team_row) -> SubmitOutcome:
        self._discard_unscored(row.digest)
        if row.team_id != team_row.id:
            raise rules.NotAllowed(
                f"this file was already submitted by another team (submission {row.id}); "
                "expected a file of your own"
            )
        return SubmitOutcome(
            int(row.id), row.status, True, self.store.messages(int(row.id)),
            self.rank_of(row.id), row.input_kind,
        )  # fmt: skip

    @staticmethod
    def _answered_fingerprint(stored: Path) -> str | None:
        import h5py

        try:
            with h5py.File(stored, "r") as h5:
                v = h5.attrs.get("data_fingerprint")
        except Exception:  # not HDF5, truncated, ...: the validator says what is wrong
            return None
        return v.decode("utf-8", "replace") if isinstance(v, bytes) else v

    def _validate(self, stored: Path, cfg: BoardConfig) -> tuple[list[Message], dict, bool]:
        """Validator messages, the file's settings, data fingerprint, track and input kind."""
        from cartbench.predictions import open_predictions, validate_against
        from cartbench.predictions.validate import DataInputs

        fp = self._answered_fingerprint(stored)
        kind = next((k for k in INPUT_KINDS if cfg.fingerprints[k] == fp), "single")
        labels = cfg.labels[kind]
        inputs = self._inputs.get(kind)
        if inputs is None:
            full = DataInputs.from_file(labels)
            # Only inputs (ids, N, command counts, fingerprint) are used; no path reaches a
            # message. The labels never change once the board is configured.
            inputs = self._inputs[kind] = DataInputs(
                full.sample_ids, full.command_count, full.num_points, full.fingerprint,
                full.track, None,
            )  # fmt: skip
        rep = validate_against(stored, inputs)
        messages = [
            Message(m.level, m.field, redact(m.text, labels), m.sample_id) for m in rep.messages
        ]
        if fp is not None and fp not in cfg.fingerprints.values():
            messages.append(Message(
                "error", "data_fingerprint",
                "expected predictions for one of the board's public files: "
                + ", ".join(f"{PUBLIC_NAMES[k]} ({cfg.fingerprints[k]})" for k in INPUT_KINDS),
            ))  # fmt: skip
        attrs = {"settings": "{}", "data_fingerprint": None, "track": None, "input_kind": None}
        if rep.ok:
            with open_predictions(stored) as p:
                attrs = {
                    "settings": json.dumps(p.info.settings, sort_keys=True),
                    "data_fingerprint": p.info.data_fingerprint,
                    "track": p.info.data_track,
                    "input_kind": kind,
                }
        return messages, attrs, rep.ok

    # scoring (worker) ---------------------------------------------------------------------
    def claim_next(self, owner: str, lease_s: float = DEFAULT_LEASE_S):
        """The next queued submission, claimed for ``owner`` (None when the queue is empty)."""
        return self.store.claim(owner, time.time(), lease_s, max_attempts=MAX_ATTEMPTS)

    def score_claimed(self, row, owner: str, lease_s: float = DEFAULT_LEASE_S) -> str:
        """Score a submission claimed by ``owner``; returns ``scored``, ``failed``, or ``lost``
        (the lease went to another worker; nothing was stored)."""
        cfg = self.config()
        labels = cfg.labels[row.input_kind or "single"]
        stored = self.stored_path(row.digest)
        with _LeaseKeeper(self.store, int(row.id), owner, lease_s):
            try:
                scored = score(stored, labels)
            except Exception as exc:  # recorded; the author sees a redacted message
                text = redact(f"scoring failed: {type(exc).__name__}: {exc}", labels)
                done = self.store.set_status(
                    int(row.id), "failed", rules.iso(rules.now_utc()),
                    [Message("error", "scoring", text)], owner=owner,
                )  # fmt: skip
                if done:
                    self._discard_unscored(row.digest)
                return "failed" if done else "lost"
        done = self.store.store_results(
            int(row.id), scored.columns, scored.report, scored.sample_rows,
            rules.iso(rules.now_utc()), owner=owner,
        )  # fmt: skip
        return "scored" if done else "lost"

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

    def owned(self, sub_id: int, team_row):
        """Submission ``sub_id`` if it is ``team_row``'s; another team's is refused."""
        row = self.store.submission(int(sub_id))
        if row is None or row.team_id != team_row.id:
            got = "none" if row is None else "another team's"
            error = rules.NoSuchSubmission if row is None else rules.NotAllowed
            raise error(
                f"submission {sub_id}: expected a submission of team {team_row.name!r}, got "
                f"{got}; a team can see and change only its own entries"
            )
        return row

    def withdraw(self, sub_id: int, *, team_row) -> None:
        self.owned(sub_id, team_row)
        self.store.update_submission(sub_id, withdrawn=True)

    def rename(self, sub_id: int, method: str, *, team_row) -> None:
        self.owned(sub_id, team_row)
        self.store.update_submission(sub_id, method=rules.check_method(method))

    def rescore(
        self, sub_id: int, *, admin_token: str | None, replace: bool = False
    ) -> RescoreOutcome:
        """Score the stored file again with the board's labels and compare with the stored
        numbers (exact equality); operator only."""
        self.require_admin(admin_token)
        row = self.submission(sub_id)
        if row.status != "scored" or row.digest is None:
            raise CartbenchError(
                f"submission {sub_id}: expected a scored submission, got {row.status}"
            )
        labels_path = self.config().labels[row.input_kind or "single"]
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
