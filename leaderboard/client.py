"""A team's side of the HTTP service: upload a prediction file, read its own submissions.

Standard library only (``urllib``), so a method author needs nothing beyond cartbench. The file is
streamed from disk with its ``Content-Length``; the token goes in ``Authorization: Bearer``.
"""

from __future__ import annotations

import json
import os
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

from cartbench.errors import CartbenchError


class ServerAnswer(CartbenchError):
    """The service answered with an error: ``status`` the HTTP status, ``body`` its JSON."""

    def __init__(self, status: int, body: dict) -> None:
        self.status, self.body = status, body
        super().__init__(f"HTTP {status}: {body.get('error') or body}")


def _call(req: urllib.request.Request, timeout: float) -> tuple[int, dict]:
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, json.loads(r.read() or b"{}")
    except urllib.error.HTTPError as exc:
        raw = exc.read()
        try:
            body = json.loads(raw)
        except ValueError:
            body = {"error": raw.decode("utf-8", "replace")[:500]}
        return exc.code, body
    except urllib.error.URLError as exc:
        raise CartbenchError(
            f"{req.full_url}: expected a cartbench leaderboard service, got no answer "
            f"({exc.reason})"
        ) from exc


def _url(server: str, path: str, query: dict | None = None) -> str:
    q = {k: v for k, v in (query or {}).items() if v not in (None, "")}
    return server.rstrip("/") + path + ("?" + urllib.parse.urlencode(q) if q else "")


def upload(
    server: str,
    token: str,
    pred: str | os.PathLike,
    *,
    method: str,
    description: str = "",
    paper_url: str | None = None,
    code_url: str | None = None,
    timeout: float = 600.0,
) -> tuple[int, dict]:
    """Upload ``pred``; returns ``(HTTP status, JSON answer)`` (202 queued, 200 a file sent
    before, 4xx refused with an ``error``)."""
    path = Path(pred)
    if not path.is_file():
        raise CartbenchError(f"{path}: expected a prediction file, got no such file")
    url = _url(server, "/api/submissions", {"method": method, "description": description,
                                             "paper_url": paper_url, "code_url": code_url})
    with open(path, "rb") as f:
        req = urllib.request.Request(
            url, data=f, method="POST",
            headers={"Authorization": f"Bearer {token}",
                     "Content-Type": "application/octet-stream",
                     "Content-Length": str(path.stat().st_size)},
        )  # fmt: skip
        return _call(req, timeout)


def get(server: str, token: str | None, path: str, timeout: float = 60.0) -> tuple[int, dict]:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    return _call(urllib.request.Request(_url(server, path), headers=headers), timeout)


def wait_scored(server: str, token: str, sub_id: int, timeout_s: float) -> dict:
    """Poll a submission until it leaves ``received`` or ``timeout_s`` seconds pass."""
    deadline = time.monotonic() + timeout_s
    while True:
        code, body = get(server, token, f"/api/submissions/{sub_id}")
        if code != 200:
            raise ServerAnswer(code, body)
        if body["status"] != "received" or time.monotonic() > deadline:
            return body
        time.sleep(1.0)
