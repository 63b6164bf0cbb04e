"""Logs that run for weeks: files cut into pieces, pieces named, old pieces removed, and a
directory or a list of pieces read back as the one recording it is.

A sink asked to split (``--split-s`` of log time, ``--split-mb`` of file size, as ROS 2 bags
split) closes its file between two messages and opens the next piece; each piece is a
complete file (header, metadata, attachments, index) readable on its own. Pieces are named

    ``<stem>_<asset>_<YYYYmmddTHHMMSSZ>_<index>.<ext>``

after the path given (``logs/twin.mcap`` gives ``logs/twin_<asset>_..._0000.mcap``), the asset
(the last part of the Zenoh prefix ``gearbox/<asset>``), the UTC wall time at which the piece
was opened and its index in the run (from 0, four digits or more). Each MCAP piece's
``gear_twin`` metadata record also names the run (``recording_id``), the piece's index and
its UTC start. Retention (``--keep-files N``, ``--keep-hours H``) removes the oldest finished
pieces of the run: never the piece being written.
"""

from __future__ import annotations

import errno
import os
import re
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from bridges.epochs import utc_stamp

__all__ = [
    "PIECE_PATTERN",
    "PieceNamer",
    "Retention",
    "SplitPolicy",
    "expand_inputs",
    "piece_sort_key",
]

PIECE_PATTERN = re.compile(
    r"^(?P<stem>.*)_(?P<asset>[^_]*)_(?P<utc>\d{8}T\d{6}Z)_(?P<index>\d{4,})\.(?P<ext>[^.]+)$")
"""A piece's file name: stem, asset, UTC start and index."""


def asset_name(prefix: str | None) -> str:
    """The asset of a Zenoh prefix ``gearbox/<asset>`` (its last part), file-name safe."""
    last = (prefix or "twin").rstrip("/").rsplit("/", 1)[-1] or "twin"
    return re.sub(r"[^A-Za-z0-9.-]+", "-", last)


@dataclass(frozen=True)
class SplitPolicy:
    """When to start a new piece: after ``split_s`` of log time, or once a piece holds
    ``split_mb`` megabytes (10^6 bytes), whichever comes first. Both None: never."""

    split_s: float | None = None
    split_mb: float | None = None

    def __post_init__(self) -> None:
        for name in ("split_s", "split_mb"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and v < float("inf")):
                raise ValueError(f"{name} must be a positive finite number, got {v}")

    @property
    def enabled(self) -> bool:
        return self.split_s is not None or self.split_mb is not None

    @property
    def split_ns(self) -> int | None:
        return None if self.split_s is None else max(1, int(round(self.split_s * 1e9)))

    @property
    def split_bytes(self) -> int | None:
        return None if self.split_mb is None else max(1, int(self.split_mb * 1e6))


@dataclass(frozen=True)
class Retention:
    """Which finished pieces to keep: the newest ``keep_files`` (the open piece counts as
    one), and/or those finished within the last ``keep_hours``."""

    keep_files: int | None = None
    keep_hours: float | None = None

    def __post_init__(self) -> None:
        if self.keep_files is not None and self.keep_files < 1:
            raise ValueError(f"keep_files must be at least 1, got {self.keep_files}")
        if self.keep_hours is not None and not (0 < self.keep_hours < float("inf")):
            raise ValueError(f"keep_hours must be a positive finite number, got "
                             f"{self.keep_hours}")

    def expired(self, finished: Sequence[tuple[str, float]], now_s: float | None = None,
                *, one_open: bool = True) -> list[str]:
        """Paths of ``finished`` pieces (``(path, wall time finished)``, oldest first) to
        remove, with one more piece (the open one) on disk unless ``one_open`` is False."""
        now_s = time.time() if now_s is None else now_s
        drop: set[str] = set()
        if self.keep_files is not None:
            excess = len(finished) + int(one_open) - self.keep_files
            drop.update(p for p, _t in finished[:max(0, excess)])
        if self.keep_hours is not None:
            drop.update(p for p, t in finished if now_s - t > self.keep_hours * 3600.0)
        return [p for p, _t in finished if p in drop]


class PieceNamer:
    """Names the pieces of one sink's run (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str], asset: str) -> None:
        path = os.fspath(path)
        root, ext = os.path.splitext(path)
        self.root = root
        self.ext = ext or ".mcap"
        self.asset = asset_name(asset)
        self.index = 0

    def next(self, now_s: float | None = None) -> tuple[str, int, str]:
        """``(path, index, utc)`` of the next piece."""
        utc = utc_stamp(now_s)
        index = self.index
        self.index += 1
        return f"{self.root}_{self.asset}_{utc}_{index:04d}{self.ext}", index, utc


def piece_sort_key(path: str) -> tuple:
    """Order of pieces: by UTC start then index for piece names, by name otherwise."""
    m = PIECE_PATTERN.match(os.path.basename(path))
    if m is None:
        return (1, os.path.basename(path), 0)
    return (0, f"{m['stem']}_{m['asset']}_{m['utc']}", int(m["index"]))


def expand_inputs(paths: Iterable[str | os.PathLike[str]], exts: tuple[str, ...]
                  ) -> list[str]:
    """Input paths with each directory replaced by its files ending in one of ``exts``, in
    piece order (:func:`piece_sort_key`); files given by name are kept in the order given.

    Raises ``FileNotFoundError`` for a missing path and ``ValueError`` for a directory that
    holds no such file.
    """
    out: list[str] = []
    for p in paths:
        p = os.fspath(p)
        if not os.path.lexists(p):
            raise FileNotFoundError(errno.ENOENT, "no such file or directory", p)
        if os.path.isdir(p):
            found = sorted((os.path.join(p, n) for n in os.listdir(p)
                            if n.lower().endswith(exts)
                            and os.path.isfile(os.path.join(p, n))),
                           key=piece_sort_key)
            if not found:
                raise ValueError(f"{p} is a directory without any {'/'.join(exts)} file")
            out.extend(found)
        else:
            out.append(p)
    return out


def recording_groups(paths: Sequence[str]) -> list[list[str]]:
    """MCAP files grouped by the run that wrote them (the ``recording_id`` of their
    ``gear_twin`` metadata), groups and files in the order given; a file without one is a
    recording of its own."""
    from bridges.mcap_io import METADATA_NAME, read_metadata

    groups: dict[str, list[str]] = {}
    for p in paths:
        try:
            rid = read_metadata(p).get(METADATA_NAME, {}).get("recording_id") or p
        except (OSError, ValueError):
            rid = p  # not readable as MCAP: its reader will say why
        groups.setdefault(rid, []).append(p)
    return list(groups.values())


def _first_log_time(path: str) -> int:
    """A lower bound of a file's log times: its summary's start time, else 0."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            stats = make_reader(f).get_summary().statistics
        return int(stats.message_start_time) if stats.message_count else 2**64
    except Exception:  # noqa: BLE001 - unfinished or damaged: no bound
        return 0


def read_pieces(paths: Sequence[str], topics: Iterable[str] | None = None):
    """The messages of the pieces of one recording as one stream in log-time order, as
    :func:`bridges.mcap_io.read_raw` reads one file: a stable merge (among equal times,
    earlier pieces first, then file order). Pieces are read one after another; a message is
    let out once no later piece can hold an earlier one (from the pieces' summaries), so only
    about one piece is in memory at a time."""
    import heapq

    from bridges.mcap_io import read_raw

    topics = None if topics is None else list(topics)
    if len(paths) == 1:
        yield from read_raw(paths[0], topics=topics)
        return
    bound = [_first_log_time(p) for p in paths]
    for k in range(len(bound) - 2, -1, -1):  # the earliest time any later piece may hold
        bound[k] = min(bound[k], bound[k + 1])
    pending: list[tuple[int, int, object]] = []
    seq = 0
    for k, p in enumerate(paths):
        for m in read_raw(p, topics=topics):
            heapq.heappush(pending, (m.log_time_ns, seq, m))
            seq += 1
        later = bound[k + 1] if k + 1 < len(paths) else 2**64
        while pending and pending[0][0] < later:
            yield heapq.heappop(pending)[2]
    while pending:
        yield heapq.heappop(pending)[2]


def epoch_offsets(paths: Sequence[str]) -> list[int]:
    """Log-time offsets of the epochs after the first (``gear_twin_epoch_<k>`` records,
    :mod:`bridges.epochs`) found in the files, ascending."""
    from bridges.mcap_io import read_metadata

    offsets: set[int] = set()
    for p in paths:
        for name, md in read_metadata(p).items():
            if name.startswith("gear_twin_epoch_") and md.get("epoch", "0") != "0":
                try:
                    offsets.add(int(md["log_time_offset_ns"]))
                except (KeyError, ValueError):
                    continue
    return sorted(offsets)
