"""Publish a board: a self-contained static HTML page (``index.html``) and Markdown
(``leaderboard.md``).

Tables follow the Table 1-3 layouts, one row per scored (not withdrawn) submission in rank order,
then the paper's rows marked as references. Every column's heading, unit, sort direction and
decimals come from :mod:`leaderboard.columns`. The page loads nothing from the network (inline
CSS and JS, a Content-Security-Policy that forbids other sources) and sorts a table when a header
is clicked. All user text is escaped; only http/https links are made. The same database renders
to the same bytes.
"""

from __future__ import annotations

import html
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from string import Template

from cartbench.errors import CartbenchError
from leaderboard.columns import TABLES, Column, Table, columns_of, paper_rows, rank_order
from leaderboard.rules import safe_url

DASH = "-"
INPUT_LABELS = {"single": "single (one cloud)", "pair": "pair (with the after-cloud)"}
TITLE = "cartbench leaderboard"
REFERENCE_NOTE = (
    "Rows marked 'paper' are the numbers printed in the Cart paper (CVPR 2023), shown for "
    "reference and not ranked; the paper's lengths are in its own normalised units, ours in D "
    "(the rest bounding-box diagonal)."
)


@dataclass(frozen=True)
class Entry:
    rank: int
    id: int
    team: str
    method: str
    description: str
    paper_url: str | None
    code_url: str | None
    day: str
    track: str
    #: ``single`` (one cloud) or ``pair`` (also the after-cloud): the public file answered.
    input_kind: str
    values: dict[str, float | None]


def entries(board) -> list[Entry]:
    """Scored, not withdrawn submissions of ``board`` (a :class:`leaderboard.flow.Board`),
    best first."""
    rows = {int(s.id): (s, v) for s, v in board.store.scored()}
    order = rank_order([(i, v) for i, (_s, v) in rows.items()])
    out = []
    for rank, i in enumerate(order, 1):
        s, v = rows[i]
        out.append(
            Entry(rank, i, s.team, s.method, s.description or "", s.paper_url, s.code_url, s.day,
                  s.track or "?", s.input_kind or "single", v)
        )
    return out


def fmt(value: float | None, col: Column) -> str:
    return DASH if value is None else f"{value:.{col.spec.decimals}f}"


def _paper() -> dict:
    from cartbench.evaluation.tables import paper_tables

    return paper_tables()


def _table_has_values(table: Table, items: list[Entry]) -> bool:
    return any(e.values.get(c.key) is not None for e in items for c in columns_of(table.id))


# HTML ------------------------------------------------------------------------------------
def _e(text: str) -> str:
    return html.escape(text, quote=True)


def _link(url: str | None, text: str) -> str:
    if not safe_url(url):
        return _e(text)
    return f'<a href="{_e(url)}" rel="nofollow noopener">{_e(text)}</a>'


def _th(col: Column) -> str:
    m = col.spec
    title = f"{m.label}, {m.unit}, {m.better} is better"
    return (
        f'<th data-sortable data-key="{_e(col.key)}" data-better="{m.better}" title="{_e(title)}">'
        f'{_e(col.heading)}<br><span class="unit">{_e(m.unit)} {m.arrow}</span></th>'
    )


def _td(value: float | None, col: Column) -> str:
    v = "" if value is None else repr(float(value))
    return f'<td class="num" data-v="{v}">{fmt(value, col)}</td>'


def _html_table(table: Table, items: list[Entry], paper: dict) -> str:
    cols = columns_of(table.id)
    head = (
        '<tr><th data-sortable data-key="rank" data-better="lower">Rank</th>'
        '<th data-sortable data-type="text">Team</th><th data-sortable data-type="text">Method</th>'
        + "".join(_th(c) for c in cols)
        + "</tr>"
    )
    body = []
    n = 0
    for e in items:
        method = _link(e.code_url, e.method)
        if e.input_kind == "pair":
            method += ' <span class="input">(pair input)</span>'
        if safe_url(e.paper_url):
            method += f" [{_link(e.paper_url, 'paper')}]"
        body.append(
            f'<tr class="entry" data-id="{e.id}" data-input="{_e(e.input_kind)}" data-order="{n}">'
            f'<td class="num" data-v="{e.rank}">{e.rank}</td>'
            f"<td>{_e(e.team)}</td><td>{method}</td>"
            + "".join(_td(e.values.get(c.key), c) for c in cols)
            + "</tr>"
        )
        n += 1
    for name, values in paper_rows(table, paper):
        body.append(
            f'<tr class="reference" data-order="{n}"><td class="num" data-v="">paper</td>'
            f"<td>paper (reference)</td><td>{_e(name)}</td>"
            + "".join(_td(values.get(c.key), c) for c in cols)
            + "</tr>"
        )
        n += 1
    return (
        f'<section id="{table.id}">\n<h2>{_e(table.title)}</h2>\n'
        f'<table class="board" data-table="{table.id}">\n<thead>{head}</thead>\n<tbody>\n'
        + "\n".join(body)
        + "\n</tbody>\n</table>\n</section>"
    )


def _entry_links(e: Entry, link: Callable[[str, str], str]) -> str:
    """The entry's paper and code links that are safe to show, each written by ``link(url,
    label)``, separated by spaces."""
    return " ".join(
        link(u, label) for u, label in ((e.paper_url, "paper"), (e.code_url, "code"))
        if safe_url(u)
    )  # fmt: skip


def _html_entries(items: list[Entry]) -> str:
    rows = []
    for e in items:
        links = _entry_links(e, _link)
        rows.append(
            f'<tr data-order="{e.rank - 1}"><td class="num" data-v="{e.rank}">{e.rank}</td>'
            f'<td class="num" data-v="{e.id}">{e.id}</td><td>{_e(e.team)}</td>'
            f"<td>{_e(e.method)}</td><td>{_e(INPUT_LABELS.get(e.input_kind, e.input_kind))}</td>"
            f"<td>{_e(e.track)}</td><td>{_e(e.day)}</td><td>{links}</td>"
            f'<td><div class="desc">{_e(e.description)}</div></td></tr>'
        )
    return (
        '<section id="entries">\n<h2>Submissions</h2>\n<table class="board" data-table="entries">\n'
        '<thead><tr><th data-sortable data-better="lower">Rank</th>'
        '<th data-sortable data-better="lower">ID</th><th data-sortable data-type="text">Team</th>'
        '<th data-sortable data-type="text">Method</th><th>Input</th><th>Track</th>'
        "<th>Submitted (UTC)</th>"
        "<th>Links</th><th>Description</th></tr></thead>\n<tbody>\n"
        + "\n".join(rows)
        + "\n</tbody>\n</table>\n</section>"
    )


def _template(name: str) -> str:
    return resources.files("leaderboard").joinpath("templates", name).read_text("utf-8")


def render_html(items: list[Entry], info: dict) -> str:
    paper = _paper()
    parts = []
    for t in TABLES:
        if t.id == "t3_unseen" and not _table_has_values(t, items):
            parts.append(
                f'<section id="{t.id}"><h2>{_e(t.title)}</h2><p class="note">No submission has '
                "Table 3 numbers: Table 3 is scored on the unseen-category split only.</p>"
                "</section>"
            )
            continue
        parts.append(_html_table(t, items, paper))
    parts.append(_html_entries(items))
    summary = (
        f'<p class="note">Track {_e(info["track"])}; test split fingerprint '
        f'{_e(info["fingerprint"])}, '
        f"{_e(str(info['num_samples']))} samples; {len(items)} scored submissions, ranked by "
        "Table 1 average axis-direction error (then revolute motion error, then the earlier "
        "submission). Single-input entries answered the public file without the after-cloud; "
        "pair-input entries (marked) answered the one with it. Click a header to sort. "
        f"{_e(REFERENCE_NOTE)}</p>"
    )
    return Template(_template("page.html")).substitute(
        title=_e(TITLE),
        style=_template("style.css"),
        script=_template("sort.js"),
        summary=summary,
        tables="\n".join(parts),
    )


# Markdown --------------------------------------------------------------------------------
_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+!|~>-])")


def md_text(text: str) -> str:
    """Plain text for a Markdown table cell: markup escaped, one line."""
    text = " ".join(text.split())
    text = html.escape(text, quote=False)
    return _MD_SPECIAL.sub(r"\\\1", text)


def _md_link(url: str | None, text: str) -> str:
    if not safe_url(url):
        return md_text(text)
    target = "".join(f"%{ord(c):02X}" if c in "()<>[]\"'`" else c for c in url)
    return f"[{md_text(text)}]({target})"


def _md_table(table: Table, items: list[Entry], paper: dict) -> str:
    cols = columns_of(table.id)
    head = ["Rank", "Team", "Method", *(
        f"{md_text(c.heading)} ({c.spec.unit} {c.spec.arrow})" for c in cols
    )]  # fmt: skip
    lines = [
        f"### {md_text(table.title)}",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "|".join(["---:", "---", "---", *("---:" for _ in cols)]) + "|",
    ]
    for e in items:
        cells = [str(e.rank), md_text(e.team), _md_link(e.code_url, e.method)]
        if e.input_kind == "pair":
            cells[2] += " (pair input)"
        cells += [fmt(e.values.get(c.key), c) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    for name, values in paper_rows(table, paper):
        cells = ["*paper*", "*paper (reference)*", f"*{md_text(name)}*"]
        cells += [fmt(values.get(c.key), c) for c in cols]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def render_markdown(items: list[Entry], info: dict) -> str:
    paper = _paper()
    out = [
        f"# {TITLE}",
        "",
        f"Track {info['track']}; test split fingerprint `{info['fingerprint']}`, "
        f"{info['num_samples']} samples; "
        f"{len(items)} scored submissions, ranked by Table 1 average axis-direction error (then "
        "revolute motion error, then the earlier submission). Arrows: \u2193 lower is better, "
        f"\u2191 higher is better. {REFERENCE_NOTE}",
    ]
    for t in TABLES:
        out.append("")
        if t.id == "t3_unseen" and not _table_has_values(t, items):
            out += [f"### {md_text(t.title)}", "", "No submission has Table 3 numbers: Table 3 is "
                    "scored on the unseen-category split only."]  # fmt: skip
            continue
        out.append(_md_table(t, items, paper))
    out += ["", "### Submissions", "", "| Rank | ID | Team | Method | Input | Track | "
            "Submitted (UTC) | Links | Description |",
            "|---:|---:|---|---|---|---|---|---|---|"]  # fmt: skip
    for e in items:
        links = _entry_links(e, _md_link)
        out.append(
            f"| {e.rank} | {e.id} | {md_text(e.team)} | {md_text(e.method)} | "
            f"{md_text(INPUT_LABELS.get(e.input_kind, e.input_kind))} | {e.track} | "
            f"{e.day} | {links} | "
            f"{md_text(e.description)} |"
        )
    return "\n".join(out) + "\n"


def board_info(board) -> dict:
    """What the page says about the board's split (public facts only)."""
    cfg = board.config()
    return {"fingerprint": f"{cfg.fingerprints['single']} (single input), "
            f"{cfg.fingerprints['pair']} (pair input)",
            "track": cfg.track, "num_samples": cfg.num_samples}  # fmt: skip


def page_html(board) -> str:
    """The board's page as served by the HTTP service (the same bytes as ``index.html``)."""
    return render_html(entries(board), board_info(board))


def render(board, out_dir: str | os.PathLike) -> list[Path]:
    """Write ``index.html`` and ``leaderboard.md`` of ``board`` into ``out_dir``."""
    info = board_info(board)
    items = entries(board)
    out = Path(out_dir)
    written = []
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name, text in (
            ("index.html", render_html(items, info)),
            ("leaderboard.md", render_markdown(items, info)),
        ):
            p = out / name
            tmp = out / f".{name}.partial"
            tmp.write_text(text, encoding="utf-8")
            os.replace(tmp, p)
            written.append(p)
    except OSError as exc:
        raise CartbenchError(f"cannot write the leaderboard pages to {out}: {exc}") from exc
    return written
