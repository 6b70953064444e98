"""The benchmark table that the bench scripts write (bench/record.py): a measurement replaces the oldest of
its (benchmark, metric, machine) beyond the last three, every other row and every byte outside the
markers stays, the section is created when missing, the file is replaced whole or not at all."""
import ast
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("bench_record", ROOT / "bench" / "record.py")
record = importlib.util.module_from_spec(_spec)
sys.modules["bench_record"] = record
_spec.loader.exec_module(record)

WHERE = dict(date="2027-01-02", commit_id="abc1234", machine_text="2 cores Test CPU, 8 GiB", load="0.1",
             command="python bench/theory.py", quiet=True)
TABLE_HEAD = ("| benchmark | metric | value | unit | date (UTC) | commit | machine | load | command |\n"
              "|---|---|---|---|---|---|---|---|---|\n")


def line(benchmark, metric, value, unit, date="2027-01-02", commit="abc1234", machine="2 cores Test CPU, 8 GiB",
         load="0.1", command="python bench/theory.py"):
    return f"| {benchmark} | {metric} | {value} | {unit} | {date} | {commit} | {machine} | {load} | `{command}` |\n"


def section(*lines):
    return f"{record.BEGIN}\n{record.HEADER}\n\n{TABLE_HEAD}{''.join(lines)}\n{record.END}"


def read_bytes(path):
    return Path(path).read_bytes()


def test_a_missing_section_is_appended_after_the_prose(tmp_path):
    doc = tmp_path / "benchmarks.md"
    doc.write_bytes("# Benchmarks\nProse, its last line unended".encode())
    rows = record.write("theory", {"vectorised": (1.95e7, "angles/s"), "ratio": (27, "×")}, table=doc, **WHERE)
    assert [r.value for r in rows] == ["1.95e7", "27"]
    assert doc.read_text(encoding="utf-8") == (
        "# Benchmarks\nProse, its last line unended\n\n"
        + section(line("theory", "vectorised", "1.95e7", "angles/s"), line("theory", "ratio", "27", "×")) + "\n")


def test_a_missing_file_is_created_with_the_section_only(tmp_path):
    doc = tmp_path / "docs" / "benchmarks.md"
    record.write("cg", {"text ingestion": (107.6, "MB/s")}, table=doc, **WHERE)
    assert doc.read_text(encoding="utf-8") == section(line("cg", "text ingestion", "107.6", "MB/s")) + "\n"


PROSE_BEFORE = "# Benchmarks\r\nCRLF prose, trailing spaces   \n\n`bench/theory.py` – ½ ⁴ unicode.\n\n"
PROSE_AFTER = "\nAfter the table: more prose\n\tand a tab, no final newline"


def doc_with(tmp_path, *lines):
    doc = tmp_path / "benchmarks.md"
    doc.write_bytes((PROSE_BEFORE + section(*lines) + PROSE_AFTER).encode())
    return doc


OTHERS = [line("theory", "scalar loop", "6.5e5", "angles/s", commit="1111111"),
          line("theory", "vectorised", "2e7", "angles/s", commit="2222222", machine="2-core development machine"),
          line("cg", "text ingestion", "107.6", "MB/s", commit="3333333")]


def test_a_measurement_goes_first_of_its_key_and_the_fourth_drops_the_oldest(tmp_path):
    doc = doc_with(tmp_path, OTHERS[0], line("theory", "vectorised", "1.0e7", "angles/s", date="2027-01-01"),
                   OTHERS[1], OTHERS[2])
    for value, date in ((2.0e7, "2027-01-03"), (3.0e7, "2027-01-04")):
        record.write("theory", {"vectorised": (value, "angles/s")}, table=doc, **{**WHERE, "date": date})
    three = section(OTHERS[0], line("theory", "vectorised", "3e7", "angles/s", date="2027-01-04"),
                    line("theory", "vectorised", "2e7", "angles/s", date="2027-01-03"),
                    line("theory", "vectorised", "1.0e7", "angles/s", date="2027-01-01"), OTHERS[1], OTHERS[2])
    assert read_bytes(doc) == (PROSE_BEFORE + three + PROSE_AFTER).encode()
    # the fourth of the key replaces the oldest; the other machine's row, the other rows, the prose stay
    record.write("theory", {"vectorised": (4.0e7, "angles/s")}, table=doc, **{**WHERE, "date": "2027-01-05"})
    four = section(OTHERS[0], line("theory", "vectorised", "4e7", "angles/s", date="2027-01-05"),
                   line("theory", "vectorised", "3e7", "angles/s", date="2027-01-04"),
                   line("theory", "vectorised", "2e7", "angles/s", date="2027-01-03"), OTHERS[1], OTHERS[2])
    assert read_bytes(doc) == (PROSE_BEFORE + four + PROSE_AFTER).encode()


def test_with_one_kept_a_row_replaces_the_old_one_in_its_place():
    text = PROSE_BEFORE + section(OTHERS[0], line("theory", "vectorised", "1e7", "angles/s"), OTHERS[2]) + PROSE_AFTER
    new = record.Row("theory", "vectorised", "2e7", "angles/s", "2027-02-01", "def5678", "2 cores Test CPU, 8 GiB",
                     "1.9", "python bench/theory.py --n 10")
    assert record.update(text, [new], keep=1) == PROSE_BEFORE + section(
        OTHERS[0], line("theory", "vectorised", "2e7", "angles/s", "2027-02-01", "def5678", load="1.9",
                        command="python bench/theory.py --n 10"), OTHERS[2]) + PROSE_AFTER


def test_a_new_metric_follows_its_benchmark_and_a_new_benchmark_goes_last(tmp_path):
    doc = doc_with(tmp_path, *OTHERS)
    record.write("theory", {"full solution, one case": (0.2134, "s")}, table=doc, **WHERE)
    record.write("cg", {"text ingestion": (99.0, "MB/s")}, table=doc, **{**WHERE, "machine_text": "1 cores X"})
    record.write("calibration", {"2 workers: wall time": (39.44, "s")}, table=doc, **WHERE)
    assert read_bytes(doc) == (PROSE_BEFORE + section(
        OTHERS[0], OTHERS[1], line("theory", "full solution, one case", "0.2134", "s"), OTHERS[2],
        line("cg", "text ingestion", "99", "MB/s", machine="1 cores X"),
        line("calibration", "2 workers: wall time", "39.44", "s")) + PROSE_AFTER).encode()


def test_a_new_metric_follows_the_one_before_it_in_the_same_measurement(tmp_path):
    first = [line("calibration", "1 worker: wall time", "141.7", "s", load="shared"),
             line("calibration", "2 workers: wall time", "76.6", "s", load="shared"),
             line("calibration", "2 workers / goal (60 s)", "1.28", "", load="shared")]
    doc = doc_with(tmp_path, *first)
    record.write("calibration", {"1 worker: wall time": (71.3, "s"), "1 worker: iterations": (4, ""),
                                 "2 workers: wall time": (39.4, "s"), "2 workers: iterations": (4, ""),
                                 "2 workers / goal (60 s)": (0.657, ""), "both fits give back e and c": (True, "")},
                 table=doc, **WHERE)
    assert read_bytes(doc) == (PROSE_BEFORE + section(
        line("calibration", "1 worker: wall time", "71.3", "s"), first[0],
        line("calibration", "1 worker: iterations", "4", ""),
        line("calibration", "2 workers: wall time", "39.4", "s"), first[1],
        line("calibration", "2 workers: iterations", "4", ""),
        line("calibration", "2 workers / goal (60 s)", "0.657", ""), first[2],
        line("calibration", "both fits give back e and c", "yes", "")) + PROSE_AFTER).encode()


def test_the_file_is_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    doc = doc_with(tmp_path, *OTHERS)
    before, inode = read_bytes(doc), doc.stat().st_ino

    def interrupted(src, dst):
        raise OSError("interrupted")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", interrupted)
        with pytest.raises(OSError, match="interrupted"):
            record.write("theory", {"vectorised": (3e7, "angles/s")}, table=doc, **WHERE)
    assert read_bytes(doc) == before and sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]
    record.write("theory", {"vectorised": (3e7, "angles/s")}, table=doc, **WHERE)
    # a new file renamed onto the old name, not the old file written in place; no temporary left
    assert doc.stat().st_ino != inode and sorted(p.name for p in tmp_path.iterdir()) == ["benchmarks.md"]


@pytest.mark.parametrize("broken", [
    f"{record.BEGIN}\n{record.BEGIN}\n{record.END}\n", f"{record.END}\n{record.BEGIN}\n", f"prose\n{record.BEGIN}\n",
    f"{record.BEGIN}\n{TABLE_HEAD}| theory | vectorised | 1 |\n{record.END}\n",
    f"{record.BEGIN}\n| benchmark | metric | value |\n|---|---|---|\n{record.END}\n"])
def test_a_broken_section_is_refused_and_the_file_left_alone(tmp_path, broken):
    doc = tmp_path / "benchmarks.md"
    doc.write_text(broken, encoding="utf-8")
    with pytest.raises(ValueError, match="benchmark table"):
        record.write("theory", {"vectorised": (3e7, "angles/s")}, table=doc, **WHERE)
    assert doc.read_text(encoding="utf-8") == broken


def test_a_cell_with_a_pipe_reads_back_as_written():
    row = record.Row("main_job, 2 ranks", "a | b", "1", "s", "2027-01-02", "abc1234+dirty", "m", "", "x | y")
    assert row.line() == "| main_job, 2 ranks | a \\| b | 1 | s | 2027-01-02 | abc1234+dirty | m |  | `x \\| y` |"
    assert record.Row.parse(row.line()) == row


@pytest.mark.parametrize("value, cell", [(1.95e7, "1.95e7"), (5e-5, "5e-5"), (0.983, "0.983"), (332.04, "332"),
                                         (27, "27"), ("1.9e7–2.0e7", "1.9e7–2.0e7"), (True, "yes"), (1e100, "1e100")])
def test_values_are_four_significant_digits_with_a_plain_exponent(value, cell):
    assert record.format_value(value) == cell


def test_the_machine_is_its_cores_model_and_memory(tmp_path):
    cpuinfo, meminfo = tmp_path / "cpuinfo", tmp_path / "meminfo"
    cpuinfo.write_text("processor\t: 0\nmodel name\t: AMD EPYC  7B12\n\nprocessor\t: 1\nmodel name\t: AMD EPYC 7B12\n")
    meminfo.write_text("MemTotal:       24683768 kB\nMemFree:        1000 kB\n")
    assert record.machine(cpuinfo, meminfo) == "2 cores AMD EPYC 7B12, 24 GiB"
    assert record.machine(tmp_path / "none", tmp_path / "none").startswith(f"{os.cpu_count()} cores ")


def test_the_commit_is_head_and_dirty_by_a_tracked_change_other_than_the_table(tmp_path):
    repo = tmp_path / "repo"
    (repo / "docs").mkdir(parents=True)
    table = repo / "docs" / "benchmarks.md"
    table.write_text("# Benchmarks\n")
    (repo / "code.py").write_text("x = 1\n")

    def git(*args):
        return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org", *args],
                              capture_output=True, text=True, check=True).stdout.strip()

    git("init", "-q")
    git("add", ".")
    git("commit", "-q", "-m", "start")
    head = git("rev-parse", "--short", "HEAD")
    assert record.commit(table, repo) == head
    table.write_text("# Benchmarks\nrows\n")
    (repo / "new.py").write_text("untracked\n")
    assert record.commit(table, repo) == head
    (repo / "code.py").write_text("x = 2\n")
    assert record.commit(table, repo) == f"{head}+dirty"
    assert record.commit(tmp_path / "x.md", tmp_path / "not-a-repo") == "unknown"


def test_the_command_is_the_script_relative_to_the_checkout():
    assert record.this_command([str(ROOT / "bench" / "theory.py"), "--n", "10"]) == "python bench/theory.py --n 10"
    assert record.this_command(["/elsewhere/x.py", "a b"]) == "python /elsewhere/x.py 'a b'"


def test_a_measurement_by_hand_goes_in_by_the_command_line(tmp_path, capsys):
    doc = tmp_path / "benchmarks.md"
    assert record.main(["fresh clone", "--metric", "setup", "70", "s", "--metric", "range", "1.9e7–2.0e7", "1/s",
                        "--metric", "rate", "4.580e6", "atom-steps/s", "--command", "bash scripts/setup.sh",
                        "--date", "2026-12-21", "--commit", "e31e101", "--machine", "2-core development machine",
                        "--load", "idle", "--table", str(doc)]) == 0
    kw = dict(date="2026-12-21", commit="e31e101", machine="2-core development machine", load="idle",
              command="bash scripts/setup.sh")
    assert doc.read_text(encoding="utf-8") == section(
        line("fresh clone", "setup", "70", "s", **kw), line("fresh clone", "range", "1.9e7–2.0e7", "1/s", **kw),
        line("fresh clone", "rate", "4.580e6", "atom-steps/s", **kw)) + "\n"
    assert "recorded 3 measurement(s) of fresh clone" in capsys.readouterr().out


def bench_scripts():
    return sorted(p for p in (ROOT / "bench").glob("*.py") if p.name != "record.py")


@pytest.mark.parametrize("script", bench_scripts(), ids=lambda p: p.name)
def test_every_bench_script_records_what_it_measures(script):
    tree = ast.parse(script.read_text(encoding="utf-8"))
    imports = {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    calls = {f"{n.func.value.id}.{n.func.attr}" for n in ast.walk(tree) if isinstance(n, ast.Call)
             and isinstance(n.func, ast.Attribute) and isinstance(n.func.value, ast.Name)}
    assert "record" in imports and {"record.write", "record.add_arguments"} <= calls, script.name


def test_the_benchmarks_page_has_one_table_and_prose_without_commits():
    text = (ROOT / "docs" / "benchmarks.md").read_text(encoding="utf-8")
    head, rows, tail = record.split(text)
    assert rows and record.BEGIN in head and tail.startswith(record.END)
    assert record.update(text, []) == text  # the table is as the writer writes it
    prose = head.removesuffix(record.BEGIN) + tail
    hashes = [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", prose) if re.search(r"[a-f]", w) and re.search(r"\d", w)]
    assert hashes == []
