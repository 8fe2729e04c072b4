"""The board's HTTP service (FastAPI, served by uvicorn): uploads, a team's own submissions, the
ranked board as JSON, the page and the public files.

Routes (a team authenticates with ``Authorization: Bearer <team token>``):

- ``GET /``: the board's page (the same HTML as ``render``'s ``index.html``).
- ``GET /api/board``: the ranked board as JSON (every value with its unit).
- ``GET /public/single.h5``, ``GET /public/pair.h5``: the public files to predict on.
- ``POST /api/submissions?method=M[&description=..][&paper_url=..][&code_url=..]``: the body is the
  prediction file (``application/octet-stream``). A declared ``Content-Length`` over the size cap
  is refused before reading; otherwise the body is streamed into storage and cut off at the cap.
  Answers 202 (queued; a worker scores it), 200 (this file was submitted before), 422 (invalid,
  with the validator's messages), 413 (over the size cap), 429 (quota used up).
- ``GET /api/submissions``: the team's own submissions; ``GET /api/submissions/{id}``: one of
  them with its messages and numbers; ``POST /api/submissions/{id}/withdraw``;
  ``POST /api/submissions/{id}/rename?method=M``.

Errors are JSON ``{"error": "..."}``: 400 bad input (also a missing or malformed query parameter
or id), 401 wrong or no token, 403 another team's
file or submission, 404 no such submission; an unexpected failure is a 500 with no traceback.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse

from cartbench.errors import CartbenchError
from leaderboard import rules
from leaderboard.columns import BY_KEY
from leaderboard.flow import Board, SubmitOutcome
from leaderboard.hidden import INPUT_KINDS, PUBLIC_NAMES
from leaderboard.store import QuotaExceeded

PAGE_CSP = "default-src 'none'; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


def _status_of(exc: Exception) -> int:
    if isinstance(exc, rules.BadToken):
        return 401
    if isinstance(exc, rules.NoSuchSubmission):
        return 404
    if isinstance(exc, rules.NotAllowed):
        return 403
    if isinstance(exc, QuotaExceeded):
        return 429
    return 400


def _bearer(request: Request) -> str | None:
    value = request.headers.get("authorization", "")
    scheme, _, token = value.partition(" ")
    return token.strip() if scheme.lower() == "bearer" else None


def _messages(messages) -> list[dict]:
    return [
        {"level": m.level, "field": m.field, "text": m.text, "sample_id": m.sample_id}
        for m in messages
    ]


def _outcome(out: SubmitOutcome) -> dict:
    return {"id": out.id, "status": out.status, "duplicate": out.duplicate,
            "input_kind": out.input_kind, "rank": out.rank,
            "messages": _messages(out.messages)}  # fmt: skip


def _values(values: dict[str, float | None]) -> dict:
    return {
        k: {"value": v, "unit": BY_KEY[k].spec.unit} for k, v in sorted(values.items())
        if k in BY_KEY
    }  # fmt: skip


def create_app(board_dir: str | os.PathLike, db: str | None = None) -> FastAPI:
    """The service for the board in ``board_dir`` (database ``db``, default the board's)."""
    board = Board(board_dir, db)
    board.config()  # refuse to serve a board that is not configured
    app = FastAPI(title="cartbench leaderboard", docs_url=None, redoc_url=None, openapi_url=None)
    _add_error_handlers(app)
    _add_public_routes(app, board)
    _add_submission_routes(app, board)
    app.state.board = board
    return app


def _add_error_handlers(app: FastAPI) -> None:
    """Every error as JSON ``{"error": ...}``: a CartbenchError with its status, a malformed
    request 400, anything else 500 without its details."""

    @app.exception_handler(CartbenchError)
    async def _cartbench_error(_request: Request, exc: CartbenchError):
        return JSONResponse({"error": str(exc)}, status_code=_status_of(exc))

    @app.exception_handler(RequestValidationError)
    async def _bad_request(_request: Request, exc: RequestValidationError):
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e.get('loc', ()))}: expected a valid value, got none "
            f"or another ({e.get('msg', 'invalid')})"
            for e in exc.errors()
        )
        return JSONResponse({"error": problems}, status_code=400)

    @app.exception_handler(Exception)
    async def _unexpected(_request: Request, exc: Exception):
        return JSONResponse(
            {"error": f"internal error ({type(exc).__name__}); the operator has the log"},
            status_code=500,
        )


def _add_public_routes(app: FastAPI, board: Board) -> None:
    """What anyone may read: the page, the ranked board and the public test files."""

    @app.get("/", response_class=HTMLResponse)
    async def page():
        from leaderboard.render import page_html

        html = await run_in_threadpool(page_html, board)
        return HTMLResponse(html, headers={"Content-Security-Policy": PAGE_CSP})

    @app.get("/api/board")
    async def ranked():
        from leaderboard.render import entries

        items = await run_in_threadpool(entries, board)
        cfg = board.config()
        return {
            "track": cfg.track,
            "num_samples": cfg.num_samples,
            "fingerprints": cfg.fingerprints,
            "ranked_by": "Table 1 average axis-direction error (degrees), then revolute motion "
            "error (degrees), then the earlier submission",
            "entries": [
                {"rank": e.rank, "id": e.id, "team": e.team, "method": e.method,
                 "input_kind": e.input_kind, "track": e.track, "day": e.day,
                 "paper_url": e.paper_url, "code_url": e.code_url, "values": _values(e.values)}
                for e in items
            ],
        }  # fmt: skip

    @app.get("/public/{name}")
    async def public_file(name: str):
        kind = name.removesuffix(".h5")
        if kind not in INPUT_KINDS or not name.endswith(".h5"):
            return JSONResponse(
                {"error": f"expected /public/single.h5 or /public/pair.h5, got /public/{name}"},
                status_code=404,
            )
        return FileResponse(
            board.config().public[kind], media_type="application/x-hdf5",
            filename=PUBLIC_NAMES[kind],
        )  # fmt: skip


def _add_submission_routes(app: FastAPI, board: Board) -> None:
    """A team's own submissions (bearer token): upload, list, read, withdraw, rename."""

    async def team_of(request: Request):
        return await run_in_threadpool(board.team_of_token, _bearer(request))

    @app.post("/api/submissions")
    async def upload(
        request: Request,
        method: str,
        description: str = "",
        paper_url: str | None = None,
        code_url: str | None = None,
    ):
        team = await team_of(request)
        cfg = board.config()
        meta = {"team_row": team, "method": method, "description": description,
                "paper_url": paper_url, "code_url": code_url}  # fmt: skip
        declared = request.headers.get("content-length")
        if declared is not None and declared.isdigit() and int(declared) > cfg.max_bytes:
            out = await run_in_threadpool(
                lambda: board.refuse_oversize_upload(
                    size=int(declared), when="(declared size; refused before reading)", **meta
                )
            )
            return JSONResponse(_outcome(out), status_code=413)
        tmp, fd = board.incoming()
        digest, size = await _receive(request, tmp, fd, cfg.max_bytes)
        if digest is None:
            out = await run_in_threadpool(
                lambda: board.refuse_oversize_upload(
                    size=size, when="(cut off while streaming; nothing was stored)", **meta
                )
            )
            return JSONResponse(_outcome(out), status_code=413)
        out = await run_in_threadpool(lambda: board.accept_upload(tmp, digest, size, **meta))
        code = 422 if out.status == "invalid" else (200 if out.duplicate else 202)
        body = _outcome(out)
        if out.status == "invalid":
            body["error"] = "invalid prediction file; it was not scored and does not count"
        return JSONResponse(body, status_code=code)

    @app.get("/api/submissions")
    async def own_list(request: Request):
        team = await team_of(request)
        rows = await run_in_threadpool(board.store.submissions, int(team.id))
        order = await run_in_threadpool(board.ranking)
        return {
            "team": team.name,
            "submissions": [
                {"id": r.id, "method": r.method, "status": r.status, "withdrawn": r.withdrawn,
                 "input_kind": r.input_kind, "created_at": r.created_at,
                 "rank": order.index(r.id) + 1 if r.id in order else None}
                for r in rows
            ],
        }  # fmt: skip

    @app.get("/api/submissions/{sub_id}")
    async def own_one(request: Request, sub_id: int):
        team = await team_of(request)
        row = await run_in_threadpool(board.owned, sub_id, team)
        messages = await run_in_threadpool(board.store.messages, sub_id)
        values = await run_in_threadpool(board.store.results, sub_id)
        rank = await run_in_threadpool(board.rank_of, sub_id)
        return {"id": row.id, "team": team.name, "method": row.method, "status": row.status,
                "withdrawn": row.withdrawn, "input_kind": row.input_kind, "track": row.track,
                "created_at": row.created_at, "status_at": row.status_at, "rank": rank,
                "messages": _messages(messages), "values": _values(values)}  # fmt: skip

    @app.post("/api/submissions/{sub_id}/withdraw")
    async def withdraw(request: Request, sub_id: int):
        team = await team_of(request)
        await run_in_threadpool(lambda: board.withdraw(sub_id, team_row=team))
        return {"id": sub_id, "withdrawn": True}

    @app.post("/api/submissions/{sub_id}/rename")
    async def rename(request: Request, sub_id: int, method: str):
        team = await team_of(request)
        await run_in_threadpool(lambda: board.rename(sub_id, method, team_row=team))
        return {"id": sub_id, "method": rules.check_method(method)}


async def _receive(request: Request, tmp: Path, fd: int, max_bytes: int) -> tuple[str | None, int]:
    """Stream the request body into the open file ``fd`` (path ``tmp``): ("sha256:<hex>",
    bytes), or (None, bytes read) with ``tmp`` removed once it passes ``max_bytes``."""
    h = hashlib.sha256()
    size = 0
    over = False
    try:
        with os.fdopen(fd, "wb") as f:
            async for chunk in request.stream():
                size += len(chunk)
                if size > max_bytes:
                    over = True
                    break
                h.update(chunk)
                f.write(chunk)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    if over:
        Path(tmp).unlink(missing_ok=True)
        return None, size
    return "sha256:" + h.hexdigest(), size


def serve(board_dir: str | os.PathLike, db: str | None, host: str, port: int) -> None:
    """Run the service with uvicorn until interrupted."""
    import uvicorn

    app = create_app(board_dir, db)
    try:
        uvicorn.run(app, host=host, port=port, log_level="info", access_log=True)
    finally:
        app.state.board.close()
