"""The leaderboard's rules: what names, texts and links are accepted; tokens; quota; size cap.

Team names are plain identifiers (they are shown everywhere and must never look like paths or
markup); method names and descriptions are free text without control characters (escaped when
published); links must be ``http`` or ``https`` URLs. Tokens are 256-bit random strings shown
once at team registration; the store keeps only their SHA-256.
"""

from __future__ import annotations

import hashlib
import hmac
import re
import secrets
import unicodedata
from datetime import datetime, timezone
from urllib.parse import urlsplit

from cartbench.errors import CartbenchError


class NotAllowed(CartbenchError):
    """Another team's file or submission (HTTP 403)."""


class BadToken(NotAllowed):
    """A wrong or missing token (HTTP 401)."""


class NoSuchSubmission(NotAllowed):
    """A submission id that does not exist (HTTP 404)."""


DEFAULT_DAILY_QUOTA = 5
#: Largest prediction file accepted, checked from the file size before reading it.
DEFAULT_MAX_BYTES = 512 * 1024 * 1024
TEAM_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
MAX_METHOD_CHARS = 200
MAX_DESCRIPTION_CHARS = 4000
MAX_URL_CHARS = 500


def now_utc() -> datetime:
    return datetime.now(timezone.utc)


def iso(t: datetime) -> str:
    return t.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def utc_day(t: datetime) -> str:
    return t.astimezone(timezone.utc).strftime("%Y-%m-%d")


def _has_control(text: str, allow_newlines: bool) -> bool:
    for ch in text:
        if allow_newlines and ch in "\n\t":
            continue
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn"):
            return True
    return False


def _control_note(text: str, allow_newlines: bool) -> str:
    return " with control characters" if _has_control(text, allow_newlines) else ""


def check_team_name(name: str) -> str:
    """1-64 of ``A-Z a-z 0-9 _ . -``, starting with a letter or digit (no ``/``, ``..`` lead,
    NUL, spaces or markup)."""
    if not isinstance(name, str) or not TEAM_RE.fullmatch(name) or ".." in name:
        raise CartbenchError(
            f"team name: expected 1-64 characters of A-Z a-z 0-9 _ . - starting with a letter "
            f"or digit, got {name!r}"
        )
    return name


def check_method(name: str) -> str:
    name = name.strip() if isinstance(name, str) else name
    if not isinstance(name, str) or not name:
        raise CartbenchError(f"method name: expected a non-empty name, got {name!r}")
    return _check_printable("method name", name, MAX_METHOD_CHARS, False, f": {name[:80]!r}")


def check_description(text: str | None) -> str:
    return _check_printable("description", (text or "").strip(), MAX_DESCRIPTION_CHARS, True)


def _check_printable(what: str, text: str, limit: int, allow_newlines: bool,
                     shown: str = "") -> str:
    """``text`` when it has at most ``limit`` characters and no control character (newlines
    allowed when ``allow_newlines``); ``shown`` ends the error message."""
    if len(text) > limit or _has_control(text, allow_newlines=allow_newlines):
        raise CartbenchError(
            f"{what}: expected at most {limit} printable characters, got "
            f"{len(text)} characters{_control_note(text, allow_newlines)}{shown}"
        )
    return text


def safe_url(url: str | None) -> bool:
    """True for an absolute http(s) URL with a host and no whitespace or control characters."""
    if not url or len(url) > MAX_URL_CHARS or _has_control(url, allow_newlines=False):
        return False
    if any(ch.isspace() for ch in url):
        return False
    try:
        parts = urlsplit(url)
    except ValueError:
        return False
    return parts.scheme in ("http", "https") and bool(parts.hostname)


def check_url(url: str | None, what: str) -> str | None:
    if url is None or url == "":
        return None
    if not safe_url(url):
        raise CartbenchError(
            f"{what}: expected an http:// or https:// URL with a host, at most {MAX_URL_CHARS} "
            f"characters, no spaces, got {url!r}"
        )
    return url


TOKEN_PREFIX = "cbt_"


def new_token() -> str:
    """A fresh team token: ``cbt_`` and 43 URL-safe characters.

    The prefix keeps a token from starting with ``-``, which a shell command line
    (``--token -x...``) would read as an option.
    """
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def token_matches(token: str | None, token_hash: str) -> bool:
    if not token:
        return False
    return hmac.compare_digest(hash_token(token), token_hash)


def check_quota(value: int) -> int:
    if not isinstance(value, int) or value < 1:
        raise CartbenchError(f"daily quota: expected an integer >= 1, got {value!r}")
    return value


def check_max_bytes(value: int) -> int:
    if not isinstance(value, int) or value < 1:
        raise CartbenchError(f"size cap: expected a positive number of bytes, got {value!r}")
    return value
