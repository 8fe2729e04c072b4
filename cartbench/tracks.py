"""The benchmark's two tracks: how a sample's frame relates to its object frame.

- ``canonical`` (the paper's setting, the default of every preset): yaw 0, so a cloud, its axes
  and pivots are in the object frame (z up, front facing -x, rest box centred, D = 1), as in the
  paper's data (Ditto's generator imports each object at its base pose). The camera still moves.
- ``rotated``: the sample frame is the object frame turned by a yaw drawn uniformly over the full
  circle about +z, so a method cannot lean on a canonical heading. A harder track of this
  benchmark's own, reported apart from the paper's tables.

The track is recorded in every data file (attribute ``track``, and in its fingerprint), every
prediction file (``data_track``), every checkpoint, report and leaderboard row; nothing made on
one track is scored against, or predicts on, the other's data. Files written before tracks were
recorded were all drawn with the full-circle yaw and read as ``rotated``.
"""

from __future__ import annotations

from cartbench.errors import CartbenchError

TRACKS: tuple[str, ...] = ("canonical", "rotated")
DEFAULT_TRACK = "canonical"
#: What a file that records no track was made on (every file before tracks existed).
UNRECORDED_TRACK = "rotated"
#: The rotated track's yaw range, degrees about +z (the canonical track's yaw is 0).
ROTATED_YAW_RANGE_DEG: tuple[float, float] = (-180.0, 180.0)


def check_track(track: object, *, where: str = "track") -> str:
    """``track`` if it names a track, else a :class:`CartbenchError` naming what came."""
    if track not in TRACKS:
        raise CartbenchError(f"{where}: expected a track in {TRACKS}, got {track!r}")
    return str(track)


def refuse_cross_track(made_on: str, against: str, *, what: str, against_what: str) -> None:
    """Raise when something made on track ``made_on`` meets data of track ``against``."""
    if made_on != against:
        raise CartbenchError(
            f"{what} was made on the {made_on!r} track, but {against_what} is on the "
            f"{against!r} track: the tracks are never mixed (regenerate or retrain on one track)"
        )
