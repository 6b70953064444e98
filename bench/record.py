"""The measurements of the bench scripts, written by them into the table of docs/benchmarks.md.

Every bench script ends with :func:`write`: its benchmark's name and named metrics, each a value and a
unit. Each metric becomes a row of the generated section of docs/benchmarks.md (between :data:`BEGIN` and
:data:`END`) with the date (UTC), the commit (``git rev-parse --short HEAD``, ``+dirty`` when tracked
files other than the table's differ from it), the machine (CPU model, cores and memory, not its name), the
load as the bench started and the command that ran it. The last :data:`KEEP` rows of a (benchmark,
metric, machine) are kept, newest first; the section is rewritten whole and atomically, everything outside
the markers byte for byte as it was, and a missing section is appended to the file. Nobody types a
timing into the prose: docs/benchmarks.md says what each benchmark measures, this table what it measured.

A measurement no bench script makes (a timing by hand, e.g. a fresh clone's) goes in by the command line:

    python bench/record.py NAME --metric METRIC VALUE UNIT [--metric ...] --command CMD
        [--date YYYY-MM-DD] [--commit HASH] [--machine TEXT] [--load TEXT] [--table PATH]
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import fcntl
import os
import re
import shlex
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

from surfaceflow.infra.files import write_text_atomic

ROOT = Path(__file__).resolve().parent.parent
TABLE = ROOT / "docs" / "benchmarks.md"
BEGIN = "<!-- bench:table:begin -->"
END = "<!-- bench:table:end -->"
#: rows kept per (benchmark, metric, machine): the newest first, the oldest dropped
KEEP = 3
COLUMNS = ("benchmark", "metric", "value", "unit", "date (UTC)", "commit", "machine", "load", "command")
HEADER = (f"Written by the bench scripts through `bench/record.py`; do not edit it by hand. One row per "
          f"measurement; the last {KEEP} of each benchmark, metric and machine are kept, newest first. "
          "*load*: the one-minute load average as the bench started (the machine's core count: every core "
          "busy), or the conditions as stated for a measurement typed in.")
#: the one-minute load average as this process imported the module, i.e. as the bench script started
LOAD_AT_START = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
_CELL_SPLIT = re.compile(r"(?<!\\)\|")


@dataclasses.dataclass(frozen=True)
class Row:
    benchmark: str
    metric: str
    value: str
    unit: str
    date: str
    commit: str
    machine: str
    load: str
    command: str

    @property
    def key(self) -> tuple[str, str, str]:
        return self.benchmark, self.metric, self.machine

    def line(self) -> str:
        cells = [self.benchmark, self.metric, self.value, self.unit, self.date, self.commit, self.machine,
                 self.load, f"`{self.command}`" if self.command else ""]
        return "| " + " | ".join(_escape(c) for c in cells) + " |"

    @classmethod
    def parse(cls, line: str) -> Row:
        cells = [c.strip().replace("\\|", "|") for c in _CELL_SPLIT.split(line.strip())[1:-1]]
        if len(cells) != len(COLUMNS):
            raise ValueError(f"a row of the benchmark table has {len(cells)} cells, not {len(COLUMNS)}: {line!r}")
        command = cells[-1]
        if len(command) >= 2 and command.startswith("`") and command.endswith("`"):
            command = command[1:-1]
        return cls(*cells[:-1], command)


def _escape(cell: str) -> str:
    return " ".join(str(cell).split()).replace("|", "\\|")


def format_value(value) -> str:
    """A measured value as a table cell: integers as they are, other numbers to four significant digits
    with a plain exponent (1.95e7, 5e-5), text (a range, a verdict) as it is."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        text = f"{value:.4g}"
        mantissa, _, exponent = text.partition("e")
        return f"{mantissa}e{int(exponent)}" if exponent else text
    return str(value)


# --- where and on what a measurement was made --------------------------------------------------------
def commit(table=TABLE, root=ROOT) -> str:
    """``git rev-parse --short HEAD`` of the checkout ``root``, with ``+dirty`` when a tracked file differs
    from it (as ``git describe --dirty``; the table itself, which the benches write, does not count);
    ``unknown`` outside a git checkout."""
    root = Path(root).resolve()

    def git(*args: str) -> str:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, check=True)
        return out.stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        exclude = []
        if table is not None and Path(table).resolve().is_relative_to(root):
            exclude = [f":(exclude){Path(table).resolve().relative_to(root).as_posix()}"]
        dirty = git("status", "--porcelain", "--untracked-files=no", "--", ".", *exclude)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def machine(cpuinfo="/proc/cpuinfo", meminfo="/proc/meminfo") -> str:
    """The machine by what it is, not by its name: "2 cores AMD EPYC, 24 GiB" (logical cores, the first
    CPU's model, the memory to the nearest GiB)."""
    model, cores, memory = None, 0, None
    try:
        for line in Path(cpuinfo).read_text().splitlines():
            name, _, value = line.partition(":")
            if name.strip() == "processor":
                cores += 1
            elif name.strip() == "model name" and model is None:
                model = " ".join(value.split())
    except OSError:
        pass
    try:
        for line in Path(meminfo).read_text().splitlines():
            if line.startswith("MemTotal:"):
                memory = round(int(line.split()[1]) / 2 ** 20)  # kB → GiB
    except (OSError, ValueError, IndexError):
        pass
    cores = cores or os.cpu_count() or 0
    model = model or os.uname().machine
    return f"{cores} cores {model}" + (f", {memory} GiB" if memory is not None else "")


def this_command(argv=None) -> str:
    """The command that ran this bench: ``python`` and the script (relative to the checkout) with its arguments."""
    argv = list(sys.argv if argv is None else argv)
    script = Path(argv[0]).resolve() if argv and argv[0] else None
    if script is not None and script.is_relative_to(ROOT):
        argv[0] = script.relative_to(ROOT).as_posix()
    return shlex.join(["python", *argv])


def today() -> str:
    return datetime.datetime.now(datetime.timezone.utc).date().isoformat()


# --- the section ---------------------------------------------------------------------------------------
def split(text: str) -> tuple[str, list[Row], str]:
    """``text`` as (everything up to and including BEGIN, the table's rows, everything from END on); with
    no section, the text (ended by a newline) and a blank line, and BEGIN and END to follow."""
    begins, ends = text.count(BEGIN), text.count(END)
    if begins == ends == 0:
        head = text + ("\n" if text and not text.endswith("\n") else "") + ("\n" if text else "")
        return head + BEGIN, [], END + "\n"
    if begins != 1 or ends != 1 or text.index(BEGIN) > text.index(END):
        raise ValueError(f"the benchmark table needs one {BEGIN} before one {END} "
                         f"(found {begins} and {ends})")
    start, stop = text.index(BEGIN) + len(BEGIN), text.index(END)
    lines = [line for line in text[start:stop].splitlines() if line.startswith("|")]
    if lines and [c.strip() for c in lines[0].strip().strip("|").split("|")] != list(COLUMNS):
        raise ValueError(f"the benchmark table's columns are not {', '.join(COLUMNS)}: {lines[0]!r}")
    return text[:start], [Row.parse(line) for line in lines[2:]], text[stop:]


def section(rows: list[Row]) -> str:
    """What lies between the markers: the header line, then the table (blank lines around both)."""
    lines = ["", HEADER, "", "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    return "\n".join(lines + [row.line() for row in rows]) + "\n\n"


def insert(rows: list[Row], new: Row, keep: int = KEEP, after: str | None = None) -> list[Row]:
    """``rows`` with ``new`` in: before the rows of its key (of which only the newest ``keep`` stay); else
    after the last row of its benchmark and metric (another machine's); else after the last row of the
    metric ``after`` of its benchmark (the one before it in the same measurement); else after the last row
    of its benchmark; else at the end."""
    rows = list(rows)
    same = [i for i, r in enumerate(rows) if r.key == new.key]
    if same:
        position = same[0]
    else:
        metric = [i for i, r in enumerate(rows) if r.key[:2] == new.key[:2]]
        previous = [i for i, r in enumerate(rows) if (r.benchmark, r.metric) == (new.benchmark, after)]
        benchmark = [i for i, r in enumerate(rows) if r.benchmark == new.benchmark]
        position = (metric or previous or benchmark or [len(rows) - 1])[-1] + 1
    rows.insert(position, new)
    same = [i for i, r in enumerate(rows) if r.key == new.key]
    for i in reversed(same[keep:]):
        del rows[i]
    return rows


def update(text: str, new_rows: list[Row], keep: int = KEEP) -> str:
    """``text`` with ``new_rows`` (one measurement, in its order) in its table (the section created when
    missing); nothing outside the markers changes."""
    head, rows, tail = split(text)
    after = None
    for row in new_rows:
        rows = insert(rows, row, keep, after[1] if after is not None and after[0] == row.benchmark else None)
        after = (row.benchmark, row.metric)
    return head + section(rows) + tail


@contextmanager
def _locked(directory: Path):
    """One writer of the table at a time: an exclusive flock on its directory (no lock file is left)."""
    fd = os.open(directory, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def write(benchmark: str, metrics: dict, *, command: str | None = None, table=TABLE, date: str | None = None,
          commit_id: str | None = None, machine_text: str | None = None, load: str | None = None,
          quiet: bool = False) -> list[Row]:
    """Record ``metrics`` ({name: (value, unit)}) of ``benchmark`` in the table of ``table`` (rewritten
    atomically) and return the rows written. Unless given: the date is today's (UTC), the commit this
    checkout's, the machine this one, the load :data:`LOAD_AT_START` and the command :func:`this_command`."""
    table = Path(table)
    date = date or today()
    commit_id = commit_id or commit(table)
    machine_text = machine_text or machine()
    if load is None:
        load = f"{LOAD_AT_START:.1f}" if LOAD_AT_START is not None else ""
    command = this_command() if command is None else command
    rows = [Row(benchmark, name, format_value(value), unit, date, commit_id, machine_text, load, command)
            for name, (value, unit) in metrics.items()]
    table.parent.mkdir(parents=True, exist_ok=True)
    with _locked(table.parent):
        text = ""
        if table.exists():
            with open(table, encoding="utf-8", newline="") as fh:  # newline="": every byte as it is
                text = fh.read()
        write_text_atomic(table, update(text, rows))
    if not quiet:
        shown = table.resolve().relative_to(ROOT) if table.resolve().is_relative_to(ROOT) else table
        print(f"recorded {len(rows)} measurement(s) of {benchmark} in {shown} ({commit_id}, {machine_text})")
    return rows


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The bench scripts' one flag of their own: ``--no-record`` (print only, e.g. a trial at a smaller size)."""
    parser.add_argument("--no-record", action="store_true",
                        help="print the measurements only; do not write them into docs/benchmarks.md")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Record a measurement no bench script makes in docs/benchmarks.md.")
    ap.add_argument("benchmark")
    ap.add_argument("--metric", nargs=3, action="append", required=True, metavar=("NAME", "VALUE", "UNIT"))
    ap.add_argument("--command", required=True, help="the command that was timed")
    ap.add_argument("--date", help="YYYY-MM-DD (default: today, UTC)")
    ap.add_argument("--commit", dest="commit_id", help="default: this checkout's")
    ap.add_argument("--machine", dest="machine_text", help="default: this machine")
    ap.add_argument("--load", help="default: the load average now")
    ap.add_argument("--table", default=str(TABLE))
    args = ap.parse_args(argv)
    metrics = {name: (value, unit) for name, value, unit in args.metric}  # the values as given
    write(args.benchmark, metrics, command=args.command, table=args.table, date=args.date,
          commit_id=args.commit_id, machine_text=args.machine_text, load=args.load)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
