"""Streaming readers of LIGGGHTS 3.8 output, one snapshot at a time.

* :class:`TextDumpReader` — ``dump custom`` text files (columns from the ``ITEM: ATOMS`` header, in any
  order) and ``dump local`` files (``ITEM: ENTRIES``), one or many snapshots per file.
* :class:`BinaryDumpReader` — the binary form LIGGGHTS writes when a dump file name ends in ``.bin``
  (LAMMPS' pre-2019 layout: no column names in the file, so the columns come from the dump command).
* :func:`read_wall_forces` — the ``fix ave/time`` file of sidewall forces.

A snapshot that cannot be read whole (truncated by a killed run, garbled numbers, a wrong number of
columns, NaN or inf) is skipped and described in ``reader.problems``; the snapshots before it are
kept. Memory holds one snapshot (plus a read buffer), however long the file.
"""
from __future__ import annotations

import io
import queue
import struct
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv

from liggghts_inputs.thermo import join_on_step

READ_CHUNK = 1 << 22  # bytes read at a time (the read buffer is the reader's only memory besides one snapshot)
_MARKER = b"ITEM: TIMESTEP"


@dataclass(frozen=True)
class Snapshot:
    """One snapshot: ``step``; ``box`` (3, 2) lo/hi in x, y, z (SI); ``columns`` in file order;
    ``data`` name → array of shape (n,)."""

    step: int
    box: np.ndarray
    columns: tuple
    data: dict

    def __len__(self) -> int:
        return next(iter(self.data.values())).size if self.data else 0


class DumpProblem(Exception):
    """A snapshot that cannot be read whole; the message says why."""


def _parse_table(block: bytes, n_rows: int, n_columns: int) -> list[np.ndarray]:
    """n_rows × n_columns numbers separated by single spaces (LAMMPS writes a trailing one)."""
    if n_rows == 0:
        return [np.empty(0) for _ in range(n_columns)]
    first = block[: block.find(b"\n")]
    n_fields = len(first.split(b" "))  # a trailing space adds an empty field
    names = [f"c{i}" for i in range(n_fields)]
    try:
        table = pacsv.read_csv(
            io.BytesIO(block),
            read_options=pacsv.ReadOptions(column_names=names, block_size=max(1 << 20, len(block) + 1)),
            parse_options=pacsv.ParseOptions(delimiter=" "),
            convert_options=pacsv.ConvertOptions(include_columns=names[:n_columns], null_values=[],
                                                 column_types={n: pa.float64() for n in names[:n_columns]}))
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise DumpProblem(f"unreadable numbers ({' '.join(str(exc).split())[:120]})") from None
    if table.num_rows != n_rows:
        raise DumpProblem(f"{table.num_rows} rows where the header announces {n_rows}")
    columns = []
    for i in range(n_columns):
        col = table.column(i)
        if col.null_count:
            raise DumpProblem(f"missing values in column {i + 1}")
        columns.append(col.to_numpy())
    return columns


def _parse_text_snapshot(chunk: bytes) -> Snapshot:
    """One snapshot of a text dump, starting at 'ITEM: TIMESTEP'."""
    header_lines = []
    pos = 0
    for _ in range(9):
        end = chunk.find(b"\n", pos)
        if end < 0:
            raise DumpProblem("header cut short")
        header_lines.append(chunk[pos:end].decode("ascii", errors="replace"))
        pos = end + 1
    try:
        step = int(header_lines[1])
        count = int(header_lines[3])
        box = np.array([[float(v) for v in header_lines[i].split()[:2]] for i in (5, 6, 7)])
    except (ValueError, IndexError):
        raise DumpProblem("garbled header") from None
    kind = header_lines[8].split()
    if len(kind) < 3 or kind[0] != "ITEM:" or kind[1] not in ("ATOMS", "ENTRIES"):
        raise DumpProblem(f"unexpected header line {header_lines[8][:60]!r}")
    columns = tuple(kind[2:])
    if len(set(columns)) != len(columns):
        raise DumpProblem("repeated column names in the header")
    body = chunk[pos:]
    lines = body.count(b"\n")
    if lines < count:
        raise DumpProblem(f"cut short: {lines} of {count} rows")
    if lines > count:
        raise DumpProblem(f"{lines} rows where the header announces {count}")
    values = _parse_table(body, count, len(columns))
    for name, v in zip(columns, values):
        if not np.all(np.isfinite(v)):
            raise DumpProblem(f"non-finite values in column {name}")
    return Snapshot(step, box, columns, dict(zip(columns, values)))


class TextDumpReader:
    """Iterate over the snapshots of a LIGGGHTS text dump (``dump custom`` or ``dump local``)."""

    def __init__(self, path):
        self.path = Path(path)
        self.problems: list[str] = []

    def __iter__(self):
        self.problems = []
        buffer = b""
        index = 0
        with open(self.path, "rb") as fh:
            eof = False
            while not eof:
                data = fh.read(READ_CHUNK)
                eof = not data
                buffer += data
                start = buffer.find(_MARKER)
                if start < 0:
                    buffer = buffer[-len(_MARKER):]
                    continue
                if start > 0:
                    self.problems.append(f"{self.path.name}: {start} bytes before the first snapshot ignored")
                while True:
                    nxt = buffer.find(_MARKER, start + len(_MARKER))
                    if nxt < 0 and not eof:
                        break
                    chunk = buffer[start:nxt if nxt >= 0 else len(buffer)]
                    index += 1
                    try:
                        yield _parse_text_snapshot(chunk)
                    except DumpProblem as exc:
                        where = "last snapshot" if nxt < 0 else f"snapshot {index}"
                        self.problems.append(f"{self.path.name}: {where} skipped: {exc}")
                    if nxt < 0:
                        break
                    start = nxt
                buffer = buffer[start:] if not eof else b""


class BinaryDumpReader:
    """Iterate over a binary ``dump custom`` (``.bin``) file; ``columns`` are those of its dump command.

    Layout of each snapshot (native little-endian): int64 step, int64 n, int32 triclinic, int32×6
    boundary codes, float64×6 box (×9 if triclinic), int32 columns, int32 chunks, then per chunk an
    int32 count of doubles and that many doubles, n × columns in all, row by row.
    """

    _HEAD = struct.Struct("<qqi6i")

    def __init__(self, path, columns):
        self.path = Path(path)
        self.columns = tuple(columns)
        self.problems: list[str] = []

    def _read(self, fh, size: int) -> bytes:
        data = fh.read(size)
        if len(data) != size:
            raise DumpProblem(f"cut short: {len(data)} of {size} bytes")
        return data

    def __iter__(self):
        self.problems = []
        index = 0
        with open(self.path, "rb") as fh:
            while True:
                head = fh.read(self._HEAD.size)
                if not head:
                    return
                index += 1
                try:
                    if len(head) != self._HEAD.size:
                        raise DumpProblem("cut short in the header")
                    step, n, triclinic, *_ = self._HEAD.unpack(head)
                    if n < 0 or triclinic not in (0, 1):
                        raise DumpProblem("garbled header")
                    box = np.frombuffer(self._read(fh, 8 * (9 if triclinic else 6)), "<f8")[:6].reshape(3, 2).copy()
                    size_one, chunks = struct.unpack("<ii", self._read(fh, 8))
                    if size_one != len(self.columns) or chunks < 0:
                        raise DumpProblem(f"{size_one} columns per row, {len(self.columns)} expected")
                    parts = []
                    for _ in range(chunks):
                        (count,) = struct.unpack("<i", self._read(fh, 4))
                        if count < 0 or count % size_one:
                            raise DumpProblem("garbled chunk size")
                        parts.append(np.frombuffer(self._read(fh, 8 * count), "<f8"))
                    table = np.concatenate(parts) if parts else np.empty(0)
                    if table.size != n * size_one:
                        raise DumpProblem(f"{table.size // size_one} rows where the header announces {n}")
                    table = table.reshape(n, size_one)
                    if not np.all(np.isfinite(table)):
                        raise DumpProblem("non-finite values")
                except DumpProblem as exc:
                    rest = fh.read(1)
                    where = "last snapshot" if not rest else f"snapshot {index}"
                    self.problems.append(f"{self.path.name}: {where} skipped: {exc}; reading stopped")
                    return  # a binary stream cannot be resynchronised
                yield Snapshot(step, box, self.columns,
                               {c: np.ascontiguousarray(table[:, i]) for i, c in enumerate(self.columns)})


def snapshot_at(snapshots, step: int):
    """The snapshot of ``step`` from an iterator of snapshots in increasing step.

    Those before it are consumed and skipped.

    Parameters
    ----------
    snapshots : iterator
    step : int

    Returns
    -------
    Snapshot or None
        None where the iterator passes ``step`` or ends without it.
    """
    for snap in snapshots:
        if snap.step == step:
            return snap
        if snap.step > step:
            return None
    return None


def prefetch(iterable, depth: int = 2):
    """Iterate ``iterable`` in a background thread, ``depth`` items ahead.

    Parsing (pyarrow releases the GIL) then overlaps with what the consumer does with the previous snapshot (HDF5
    compression and writes); memory holds at most ``depth`` + 1 snapshots.

    Parameters
    ----------
    iterable : iterable
    depth : int, optional

    Yields
    ------
    object
        The items of ``iterable``, in order.

    Raises
    ------
    Exception
        An exception of the producer is raised in the consumer.
    """
    items: queue.Queue = queue.Queue(maxsize=depth)
    done = object()
    stop = threading.Event()

    def produce():
        try:
            for item in iterable:
                while not stop.is_set():
                    try:
                        items.put(item, timeout=0.1)
                        break
                    except queue.Full:
                        continue
                if stop.is_set():
                    return
            items.put(done)
        except BaseException as exc:  # handed to the consumer
            items.put(exc)

    thread = threading.Thread(target=produce, daemon=True)
    thread.start()
    try:
        while True:
            item = items.get()
            if item is done:
                return
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        stop.set()
        thread.join()


class ChainedReader:
    """The snapshots of the dumps of one run's flow chunks, in order, each step once (a chunk starts
    with the step its predecessor ended with); ``problems`` of every reader after the iteration."""

    def __init__(self, readers):
        self.readers = list(readers)
        self.problems: list[str] = []

    def __iter__(self):
        last = None
        for reader in self.readers:
            for snap in reader:
                if last is None or snap.step > last:
                    last = snap.step
                    yield snap
        self.problems = [p for reader in self.readers for p in reader.problems]


def read_chained_wall_forces(paths) -> dict[str, np.ndarray]:
    """:func:`read_wall_forces` of each chunk's file, joined, each step once.

    Parameters
    ----------
    paths : iterable of path-like

    Returns
    -------
    dict of str to numpy.ndarray
    """
    return join_on_step((read_wall_forces(path) for path in paths), key="step")


def read_wall_forces(path) -> dict[str, np.ndarray]:
    """Read the sidewall force file.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict of str to numpy.ndarray
        step, and the total force (x, y, z) of the z = 0 wall (``lo``) and of the z = W wall (``hi``) on the
        particles, SI. Shape (n_rows,) each; a cut-short last row is dropped.
    """
    rows = []
    for line in Path(path).read_text(errors="replace").splitlines():
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        try:
            values = [float(w) for w in words]
        except ValueError:
            continue
        if len(values) == 7 and all(np.isfinite(values)):
            rows.append(values)
    data = np.array(rows, dtype=float).reshape(-1, 7)
    names = ("step", "lo_x", "lo_y", "lo_z", "hi_x", "hi_y", "hi_z")
    return {name: data[:, i] for i, name in enumerate(names)}
