"""Where a flight's files go, so that no flight ever writes over another's.

``companion fly --out DIR`` takes a folder that holds no earlier flight (other files may be
there: a bench's truth log, a note); ``--flights-dir ROOT`` makes a new folder per flight,
``ROOT/YYYYmmdd-HHMMSS`` (UTC), with ``-2``, ``-3`` ... when two flights start in the same
second. Each folder is created with ``mkdir`` refusing an existing one, so two companions
started at once cannot share a folder either.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

from companion.flight_log import journal_path

#: the files that mark a folder as holding a flight (the summary, the log, its crash journal)
FLIGHT_FILES = ("flight.json", "flight_log.parquet", journal_path("flight_log.parquet").name)
#: the folder name of a flight started at a given UTC time
STAMP_FORMAT = "%Y%m%d-%H%M%S"
#: how many same-second folders to try before giving up (a clock stuck at one second)
MAX_SAME_SECOND = 100


class FlightDirError(ValueError):
    """A flight folder that cannot be used, named with why."""


def check_fresh(out: Path) -> None:
    """Raise :class:`FlightDirError` if ``out`` already holds a flight's files."""
    if out.exists() and not out.is_dir():
        raise FlightDirError(f"--out {out}: exists and is not a folder")
    found = [name for name in FLIGHT_FILES if (out / name).exists()]
    if found:
        raise FlightDirError(f"--out {out} already holds a flight ({', '.join(found)}): pick a new folder, "
                             "or --flights-dir to get one per flight")


def new_flight_dir(root: Path, now_utc: datetime | None = None) -> Path:
    """Create and return ``root/<UTC stamp>[-N]``, a folder no other flight has."""
    now_utc = now_utc or datetime.now(UTC)
    stamp = now_utc.astimezone(UTC).strftime(STAMP_FORMAT)
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise FlightDirError(f"--flights-dir {root}: cannot create it ({exc})") from exc
    for n in range(1, MAX_SAME_SECOND + 1):
        d = root / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            d.mkdir()
        except FileExistsError:
            continue
        except OSError as exc:
            raise FlightDirError(f"--flights-dir {root}: cannot create {d.name} ({exc})") from exc
        return d
    raise FlightDirError(f"--flights-dir {root}: {MAX_SAME_SECOND} flights already started at {stamp}")
