"""A study's table, ``runs.csv``: read back (a record cut short by a kill left out),
written a row at a time as runs end (:class:`TableWriter`), and the rows of a study run
on an engine with the ones already in the table skipped (:func:`run_rows`: resume)."""

from __future__ import annotations

import csv
import io
import json
import os
import time
from pathlib import Path

from .runners import run_dir_name, store_artifacts

TABLE = "runs.csv"
SETTINGS = "study.json"  # what every run of a table shares (config, scenario, duration)
ERR_SETTINGS = (
    "{out} holds runs of other settings ({old}, not {new}): they would be taken "
    "as done; remove it or choose another output folder"
)


def _scan_table(path: Path) -> tuple[list[str], list[dict], int, int]:
    """``runs.csv`` read back: its columns, its complete rows, the byte length they take
    and how many records at its end were cut short (0 or 1).

    The table is appended a row at a time, so a process killed while writing leaves at
    most its last record incomplete: one not ending with its line end, ending inside a
    quoted field (a value with a line break), or with fewer fields than the header. That
    record is not a result: it is left out (its run runs again). An incomplete record
    anywhere else is a damaged table: ValueError."""
    if not path.exists():
        return [], [], 0, 0
    data = path.read_bytes()
    pos = 0

    def lines():
        nonlocal pos
        for raw in io.BytesIO(data):
            pos += len(raw)
            yield raw.decode("utf-8", "surrogateescape")

    records: list[tuple[list[str], int]] = []
    reader = csv.reader(lines(), strict=True)
    cut = 0
    try:
        for fields in reader:
            if fields:  # a blank line is no record
                records.append((fields, pos))
    except csv.Error as exc:
        if pos < len(data):
            raise ValueError(f"{path}: not a table ({exc})") from None
        cut = 1  # the file ends inside a quoted field: its last record cut short
    if records and not data[: records[-1][1]].endswith(b"\n"):
        records.pop()  # its last record has no line end: cut short
        cut = 1
    if not records:
        return [], [], 0, cut
    columns, good = records[0][0], records[0][1]
    rows = []
    for k, (fields, end) in enumerate(records[1:], start=2):
        if len(fields) != len(columns):
            if k < len(records):
                raise ValueError(
                    f"{path}: record {k} has {len(fields)} fields, the header {len(columns)}"
                )
            cut = 1
            break
        rows.append(dict(zip(columns, fields)))
        good = end
    return columns, rows, good, cut


def read_table(path: Path) -> list[dict]:
    """The complete rows of the table at ``path`` ([] without one): a record its writer
    was killed in the middle of is left out (:func:`_scan_table`)."""
    return _scan_table(path)[1]


class TableWriter:
    """``runs.csv`` written as runs end: each row appended and flushed (a process killed
    loses no row it reported; at most a record cut short, which :func:`read_table` leaves
    out), never the table rewritten per row.

    The header is the table's first row's columns; a row bringing columns the header lacks
    (a run whose task has other metrics, a first run that failed) has the table rewritten
    once, with the header widened (at most once per new column: their number, not the
    runs', bounds the rewrites), into a temporary file put in place whole. The driver
    rewrites it once more at the end, in the study's order (:func:`run_rows`).

    ``rows_written``, ``bytes_written`` and ``rewrites`` count what it wrote (a
    measure of the driver's cost per run that the machine's speed does not move)."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.columns: list[str] = []
        self.rows_written = self.bytes_written = self.rewrites = 0
        self._f = None
        self._buf = io.StringIO()

    def open(self, columns: list[str], good_bytes: int) -> None:
        """Append to the table as read back (:func:`_scan_table`): a record cut short at
        its end is cut off first."""
        self.columns = list(columns)
        if self.path.exists() and self.path.stat().st_size != good_bytes:
            os.truncate(self.path, good_bytes)
        self._f = open(self.path, "a", newline="", encoding="utf-8", errors="surrogateescape")

    def _line(self, values) -> str:
        self._buf.seek(0)
        self._buf.truncate()
        csv.writer(self._buf).writerow(values)
        return self._buf.getvalue()

    def append(self, row: dict, table: list[dict]) -> None:
        """Add ``row``; ``table``: every row the file must then hold, ``row`` last (read
        only when the header must widen)."""
        if self._f is None:
            self.open([], 0)
        if not self.columns or any(k not in self.columns for k in row):
            if self.rows_written or self.path.stat().st_size:
                self.rewrite(table)
                return
            self.columns = list(row)
            self._write(self._line(self.columns))
        self._write(self._line(["" if row.get(c) is None else row[c] for c in self.columns]))
        self.rows_written += 1

    def _write(self, text: str) -> None:
        self._f.write(text)
        self._f.flush()
        self.bytes_written += len(text.encode("utf-8", "surrogateescape"))

    def rewrite(self, rows: list[dict]) -> None:
        """The whole table anew: ``rows`` under the columns they have, in the order they
        first appear; put in place whole (never half a table on disk)."""
        columns: dict[str, None] = {}
        for r in rows:
            columns.update(dict.fromkeys(r))
        self.columns = list(columns)
        tmp = self.path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="", encoding="utf-8", errors="surrogateescape") as f:
            w = csv.DictWriter(f, fieldnames=self.columns)
            w.writeheader()
            w.writerows(rows)
        if self._f is not None:
            self._f.close()
        os.replace(tmp, self.path)
        self.rewrites += 1
        self.rows_written += len(rows)
        self.bytes_written += self.path.stat().st_size
        self._f = open(self.path, "a", newline="", encoding="utf-8", errors="surrogateescape")

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


def run_rows(
    rows: list[dict],
    out: str | Path,
    engine,
    runner,
    spec_d: dict,
    label: str,
    progress=print,
    before: list[dict] = (),
    writer: TableWriter | None = None,
) -> list[dict]:
    """Run every one of ``rows`` ({"run_id", "seed", "inputs"}, optionally "dir": its
    folder under ``out/runs`` and "tags": columns to add) not yet in ``out/runs.csv`` on
    ``engine``. Each row is appended to the table as its run ends (:class:`TableWriter`;
    its files written into ``out/runs/<dir>``: :func:`store_artifacts`); once they have
    all run the table is rewritten once, holding the rows ``before`` (earlier results to
    keep) and then ``rows``, in that order. Returns the rows' results in their order."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = out / TABLE
    columns, on_disk, good_bytes, cut = _scan_table(table)
    done = {r["run_id"]: r for r in on_disk}
    settings = out / SETTINGS
    # what the runs keep on disk, and where, changes no number: not a setting of the table
    spec_s = {k: v for k, v in spec_d.items() if k not in ("record", "bags")}
    if done and settings.exists() and json.loads(settings.read_text()) != spec_s:
        raise ValueError(
            ERR_SETTINGS.format(out=out, old=settings.read_text().strip(), new=json.dumps(spec_s))
        )
    settings.write_text(json.dumps(spec_s))
    todo = [r for r in rows if r["run_id"] not in done]
    results = dict(done)
    ids = {x["run_id"] for x in rows}
    keep = [r for r in before if r["run_id"] not in ids]
    t0, failed = time.monotonic(), 0
    if cut:
        progress(f"{table}: its last row was cut short (a study killed while writing it): dropped")
    progress(
        f"{label}: {len(rows)} runs, {len(rows) - len(todo)} already done, "
        f"{len(todo)} to run on {engine.name}"
    )
    dirs = {r["run_id"]: out / "runs" / run_dir_name(r) for r in todo}
    if not spec_d.get("bags") and getattr(engine, "local", True):
        # the engine's workers share this machine's folders: bags go straight to the runs'
        spec_d = {**spec_d, "bags": os.path.abspath(out / "runs")}
    writer = writer or TableWriter(table)
    writer.open(columns, good_bytes)
    try:
        for k, row in enumerate(engine.map(runner, todo, spec_d, str(out)), start=1):
            row = store_artifacts(row, out, dirs[row["run_id"]])
            results[row["run_id"]] = row
            on_disk.append(row)
            failed += bool(row.get("error"))
            writer.append(row, on_disk)
            left = (time.monotonic() - t0) / k * (len(todo) - k)
            progress(f"  {k}/{len(todo)} done, {failed} failed, about {left:.0f} s left")
        if todo:  # in the study's order, once
            writer.rewrite(keep + [results[r["run_id"]] for r in rows if r["run_id"] in results])
    finally:
        writer.close()
    return [results[r["run_id"]] for r in rows]
