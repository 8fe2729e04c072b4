"""The scoring worker: claims queued submissions from the database and scores them.

Any number of workers may run against one board (on one machine or several sharing the database
and the board directory). Each claim is a lease (:meth:`leaderboard.store.Store.claim`) renewed
while scoring; a worker that dies (SIGKILL, power loss) stops renewing, the lease runs out after
``lease_s`` seconds and the next worker scores the submission. A result is stored only by the
worker holding the lease, so a submission is scored once. SIGTERM and SIGINT stop the worker
after the submission in hand.
"""

from __future__ import annotations

import os
import signal
import socket
import threading
from collections.abc import Callable

from leaderboard.flow import DEFAULT_LEASE_S, Board


def worker_id() -> str:
    return f"{socket.gethostname()[:40]}-{os.getpid()}-{os.urandom(3).hex()}"


def run_worker(
    board: Board,
    *,
    lease_s: float = DEFAULT_LEASE_S,
    poll_s: float = 1.0,
    exit_when_empty: bool = False,
    log: Callable[[str], None] = print,
) -> int:
    """Score queued submissions until stopped (or, with ``exit_when_empty``, until none is
    queued, waiting out other workers' leases); returns how many this worker finished."""
    owner = worker_id()
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
    done = 0
    log(f"worker {owner}: scoring queued submissions of {board.dir} (lease {lease_s:g} s)")
    while not stop.is_set():
        row = board.claim_next(owner, lease_s)
        if row is None:
            if exit_when_empty and board.store.queued() == 0:
                break
            stop.wait(poll_s)
            continue
        log(f"worker {owner}: submission {row.id} claimed (attempt {row.attempts})")
        outcome = board.score_claimed(row, owner, lease_s)
        log(f"worker {owner}: submission {row.id} {outcome}")
        done += outcome in ("scored", "failed")
    return done
