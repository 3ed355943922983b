"""A study table's rows as results, for comparing the tables of two engines or two runs of
one study: what a row found, not where or how fast it ran."""

from __future__ import annotations

from pathlib import Path

WHERE = ("pid", "wall_s", "host", "node")  # where and how fast a row ran: not its result


def results(rows: list[dict], out: Path | None = None) -> list[dict]:
    """``rows`` without the columns of :data:`WHERE`; with ``out`` (the study's folder),
    each row's params file as a path in it (two studies' folders differ)."""
    return [
        {
            k: (str(Path(v).relative_to(out)) if out and k == "params_file" and v else v)
            for k, v in r.items()
            if k not in WHERE
        }
        for r in rows
    ]
