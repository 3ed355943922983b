"""The study driver: rows appended as runs end (what it writes per run does not grow with
the runs done), a table cut short by a kill resumed exactly, a header widened honestly,
Ray waited on through a window, and each run's files sent back to the driver's folder
(its bag to the shared path the spec names), none left on the host that ran it."""

from __future__ import annotations

import csv
import io
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ric_bringup.studies.engines import InlineEngine, LocalEngine, windowed
from ric_bringup.studies.runners import check_runner
from ric_bringup.studies.spec import load_spec
from ric_bringup.studies.study import run_study
from ric_bringup.studies.table import TABLE, TableWriter, read_table


def _spec(tmp_path: Path, body: str, name: str = "spec.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(body))
    return load_spec(path)


def _quiet(_text):
    pass


def _strip(rows):
    return [
        {k: v for k, v in r.items() if k not in ("pid", "wall_s", "host", "node")} for r in rows
    ]


def _line(row: dict, columns: list[str]) -> bytes:
    buf = io.StringIO()
    csv.writer(buf).writerow(["" if row.get(c) is None else row[c] for c in columns])
    return buf.getvalue().encode()


BIG = """
    name: many
    repetitions: {n}
    seed: 2
    random:
      ric_controller.force_filter_tau_s: {{uniform: [0.02, 0.08]}}
"""


def test_the_driver_writes_one_row_per_run_however_many_runs_came_before(tmp_path):
    """3,000 ``--check`` runs: after each run the writer has written that run's own row,
    its bytes and nothing else (the old driver rewrote the k rows so far after run k), and
    read nothing; the table is rewritten once, at the end, in the study's order."""
    n = 3000
    spec = _spec(tmp_path, BIG.format(n=n))
    writer = TableWriter(tmp_path / "s" / TABLE)
    seen: list[tuple[int, int, int]] = []

    def progress(text):
        if text.startswith("  "):  # "  k/n done, ...": after each run
            seen.append((writer.rows_written, writer.bytes_written, writer.rewrites))

    rows = run_study(spec, tmp_path / "s", InlineEngine(), check_runner, progress, writer=writer)
    assert len(rows) == len(seen) == n
    table = read_table(tmp_path / "s" / TABLE)
    assert [r["run_id"] for r in table] == [r["run_id"] for r in rows]
    by_id = {r["run_id"]: r for r in rows}
    header = len(_line(dict(zip(writer.columns, writer.columns)), writer.columns))
    assert seen[0] == (1, header + len(_line(rows[0], writer.columns)), 0)
    # the inline engine runs them in the study's order: run k appended row k
    for k in range(1, n):
        rows_k = seen[k][0] - seen[k - 1][0]
        bytes_k = seen[k][1] - seen[k - 1][1]
        assert rows_k == 1 and seen[k][2] == 0, (k, seen[k - 1], seen[k])
        assert bytes_k == len(_line(by_id[rows[k]["run_id"]], writer.columns)), k
    first = sum(seen[k][1] - seen[k - 1][1] for k in range(1, 1000))
    last = sum(seen[k][1] - seen[k - 1][1] for k in range(n - 999, n))
    assert last < 1.05 * first  # rows of one shape: the bytes of the rows alone
    assert writer.rewrites == 1 and writer.rows_written == 2 * n  # the appends, the end's


def test_a_last_row_cut_short_by_a_kill_is_dropped_and_run_again(tmp_path):
    spec = _spec(tmp_path, BIG.format(n=12))
    whole = run_study(spec, tmp_path / "a", InlineEngine(), check_runner, _quiet)
    run_study(spec, tmp_path / "b", InlineEngine(), check_runner, _quiet)
    table = tmp_path / "b" / TABLE
    data = table.read_bytes()
    table.write_bytes(data[: len(data) - 9])  # the last record without its end
    told = []
    run_study(spec, tmp_path / "b", InlineEngine(), check_runner, told.append)
    assert "cut short" in told[0] and "11 already done, 1 to run" in told[1]
    assert _strip(read_table(table)) == _strip(read_table(tmp_path / "a" / TABLE))
    assert len(whole) == 12


def crash_runner(row, spec, out_dir):
    """Fails with a message of two lines (a quoted CSV field with a line break)."""
    if row["inputs"]["ric_controller.force_filter_tau_s"] < 0.05:
        raise RuntimeError("the node crashed\nafter 3 steps")
    return check_runner(row, spec, out_dir)


def test_a_record_cut_inside_a_quoted_line_break_is_dropped_too(tmp_path):
    spec = _spec(tmp_path, BIG.format(n=12))
    run_study(spec, tmp_path / "a", InlineEngine(), crash_runner, _quiet)
    table = tmp_path / "a" / TABLE
    data = table.read_bytes()
    cut = data.rindex(b"the node crashed\n") + len(b"the node crashed\n")
    kept = read_table(table)
    # the failed row last, as a study killed while writing it would leave it
    failed = [r for r in kept if r["error"]]
    assert failed and "\n" in failed[0]["error"]
    table.write_bytes(data[:cut])
    left = read_table(table)
    assert [r["run_id"] for r in left] == [r["run_id"] for r in kept][: len(left)]
    assert len(left) == [r["run_id"] for r in kept].index(_last_failed(kept))
    told = []
    run_study(spec, tmp_path / "a", InlineEngine(), crash_runner, told.append)
    assert "cut short" in told[0]
    assert _strip(read_table(table)) == _strip(kept)


def _last_failed(rows):
    return [r["run_id"] for r in rows if r["error"]][-1]


def test_a_damaged_record_in_the_middle_is_an_error_not_a_silent_loss(tmp_path):
    spec = _spec(tmp_path, BIG.format(n=4))
    run_study(spec, tmp_path / "a", InlineEngine(), check_runner, _quiet)
    table = tmp_path / "a" / TABLE
    lines = table.read_bytes().split(b"\r\n")
    lines[2] = lines[2].rsplit(b",", 2)[0]  # two fields short
    table.write_bytes(b"\r\n".join(lines))
    with pytest.raises(ValueError, match="record 3 has"):
        read_table(table)


KILLER = """
import os, signal, sys
from pathlib import Path
from ric_bringup.studies.engines import InlineEngine
from ric_bringup.studies.runners import check_runner
from ric_bringup.studies.spec import load_spec
from ric_bringup.studies.study import run_study

def runner(row, spec, out_dir):
    # the 8th run of this process never ends: the driver is killed in it
    runner.k = getattr(runner, "k", 0) + 1
    if runner.k == 8 and sys.argv[3] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    return check_runner(row, spec, out_dir)

run_study(load_spec(sys.argv[1]), sys.argv[2], InlineEngine(), runner, progress=print)
"""


def test_a_study_killed_mid_run_loses_no_row_it_wrote_and_resumes_exactly(tmp_path):
    """The driver process killed (SIGKILL) in its 8th run: the 7 rows before are on disk
    (flushed as each ended); started again it runs only the other 13, and the table ends
    as an uninterrupted study's."""
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(textwrap.dedent(BIG.format(n=20)))
    script = tmp_path / "killer.py"
    script.write_text(KILLER)

    def drive(out, how):
        return subprocess.run(
            [sys.executable, str(script), str(spec_file), str(tmp_path / out), how],
            capture_output=True,
            text=True,
            timeout=120,
        )

    assert drive("whole", "keep").returncode == 0
    killed = drive("b", "kill")
    assert killed.returncode == -9, killed.stderr
    assert len(read_table(tmp_path / "b" / TABLE)) == 7
    again = drive("b", "keep")
    assert again.returncode == 0 and "7 already done, 13 to run" in again.stdout
    assert _strip(read_table(tmp_path / "b" / TABLE)) == _strip(
        read_table(tmp_path / "whole" / TABLE)
    )


def test_a_row_with_new_columns_widens_the_header_by_one_rewrite(tmp_path):
    """A first run that failed has no metric columns; the next one brings them: the table
    is rewritten once with the wider header, then rows are appended again."""
    first = {"run_id": "a", "seed": 1, "error": "RuntimeError: x", "wall_s": 0.1}
    later = [{"run_id": c, "seed": 2, "check": 1.5, "error": "", "wall_s": 0.2} for c in "bcd"]
    path = tmp_path / TABLE
    w = TableWriter(path)
    w.open([], 0)
    table = [first]
    w.append(first, table)
    for row in later:
        table.append(row)
        w.append(row, table)
    w.close()
    assert w.rewrites == 1 and w.rows_written == 1 + 2 + 2  # a, (a b) rewritten, c, d
    back = read_table(path)
    assert [r["run_id"] for r in back] == list("abcd")
    assert back[0]["check"] == "" and back[3]["check"] == "1.5"


def test_ray_is_waited_on_through_a_window_not_the_whole_list():
    """Per run that ends, the wait sees at most the window's tasks, however many runs."""
    sizes = []
    submitted = []

    def submit(item):
        submitted.append(item)
        return item

    def wait(pending):
        sizes.append(len(pending))
        return pending[0], pending[1:]

    got = list(windowed(submit, wait, range(5000), 16))
    assert sorted(got) == list(range(5000)) == submitted
    assert max(sizes) == 16 and len(sizes) == 5000


RUN = """
    name: files
    duration: 0.2
    repetitions: 1
    record: {record}
    grid:
      ric_controller.mode: [ric]
"""


class RemoteLike(InlineEngine):
    """An engine whose workers do not see the driver's folders (a cluster's, to the
    driver): what a run leaves must come back through its result."""

    name = "remote-like"
    local = False


@pytest.mark.parametrize("engine", [LocalEngine(jobs=1), RemoteLike()], ids=["local", "remote"])
def test_a_runs_small_files_reach_the_drivers_folder_and_none_stay_where_it_ran(
    tmp_path, engine, monkeypatch
):
    scratch = tmp_path / "worker_tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))  # the worker's (a spawned one inherits it)
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", None)
    spec = _spec(tmp_path, RUN.format(record="metrics"))
    rows = run_study(spec, tmp_path / "s", engine, progress=_quiet)
    assert not rows[0]["error"], rows[0]["error"]
    run_dir = tmp_path / "s" / "runs" / rows[0]["run_id"]
    assert sorted(p.name for p in run_dir.iterdir()) == [
        "config.yaml",
        "metrics.json",
        "params.yaml",
    ]
    assert rows[0]["params_file"] == str(run_dir / "params.yaml")
    assert read_table(tmp_path / "s" / TABLE)[0]["params_file"] == str(run_dir / "params.yaml")
    from ric_bringup.studies.runners import _scratch

    assert _files(scratch) == [] and _files(_scratch()) == []  # nothing left where it ran
    if isinstance(engine, LocalEngine):  # its worker ended: its scratch folder with it
        assert list((scratch / f"ric-runs-{os.getuid()}").iterdir()) == []


def test_a_bag_goes_to_the_shared_path_the_spec_names_and_back_without_one(tmp_path):
    shared = tmp_path / "shared"
    spec = _spec(tmp_path, RUN.format(record="bag") + f"    artifacts: {{bags: {shared}}}\n")
    rows = run_study(spec, tmp_path / "s", RemoteLike(), progress=_quiet)
    rid = rows[0]["run_id"]
    assert not rows[0]["error"], rows[0]["error"]
    bag = sorted(p.name for p in (shared / rid).iterdir())
    assert "metadata.yaml" in bag and any(n.endswith(".mcap") for n in bag)
    assert sorted(p.name for p in (tmp_path / "s" / "runs" / rid).iterdir()) == [
        "config.yaml",
        "metrics.json",
        "params.yaml",
    ]
    # without a shared path, from a host that does not see the driver's folders: the bag
    # comes back with the small files
    plain = _spec(tmp_path, RUN.format(record="bag"), "plain.yaml")
    rows = run_study(plain, tmp_path / "p", RemoteLike(), progress=_quiet)
    back = tmp_path / "p" / "runs" / rows[0]["run_id"]
    names = sorted(p.name for p in back.iterdir())
    assert {"config.yaml", "metadata.yaml", "metrics.json", "params.yaml"} <= set(names)
    assert any(n.endswith(".mcap") and (back / n).stat().st_size > 1000 for n in names)


@pytest.mark.parametrize("value", ["{bags: 3}", "{logs: /x}", "/shared", "{bags: ''}"])
def test_bad_artifacts_are_refused_naming_the_key(tmp_path, value):
    with pytest.raises(ValueError, match="artifacts takes"):
        _spec(tmp_path, RUN.format(record="bag") + f"    artifacts: {value}\n")


def _files(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file()]


def leaky_runner(row, spec, out_dir):
    """Writes into its run's folder, then fails."""
    run_dir = Path(out_dir) / "runs" / row["run_id"]
    run_dir.mkdir(parents=True)
    (run_dir / "half.json").write_text("{")
    raise RuntimeError("died half way")


def test_no_file_is_left_where_a_run_failed(tmp_path):
    from ric_bringup.studies.runners import _scratch

    spec = _spec(tmp_path, BIG.format(n=3))
    rows = run_study(spec, tmp_path / "s", InlineEngine(), leaky_runner, _quiet)
    assert all("died half way" in r["error"] for r in rows)
    assert _files(_scratch()) == [] and not (tmp_path / "s" / "runs").exists()


def test_the_driver_bench_reports_one_row_per_run_first_and_last():
    from ric_lab.bench.driver import bench_driver

    (r,) = bench_driver(sizes=(400,), local=False, progress=_quiet)
    assert r["runs"] == 400 and r["window"] == 200 and r["rewrites"] == 1
    assert r["first"]["rows"] == r["last"]["rows"] == 1.0
    assert r["first"]["bytes"] > 50 and r["last"]["bytes"] > 50


def test_the_scratch_folders_of_ended_processes_are_removed(tmp_path, monkeypatch):
    import tempfile

    from ric_bringup.studies import runners

    ended = subprocess.Popen(["true"])
    ended.wait()
    base = tmp_path / f"ric-runs-{os.getuid()}"
    (base / str(ended.pid)).mkdir(parents=True)
    (base / str(ended.pid) / "left.json").write_text("{}")
    (base / str(os.getppid())).mkdir()  # a live process's: kept
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setattr(runners, "_SCRATCH", {})
    mine = runners._scratch()
    assert mine == base / str(os.getpid()) and mine.is_dir()
    assert sorted(p.name for p in base.iterdir()) == sorted([str(os.getpid()), str(os.getppid())])
