"""The results table of a map as files: ``results.csv`` (written and read back) and ``results.parquet``.

Both hold the columns :data:`~hdc_pin.reachability.worker.COLUMNS`, one row per
finished goal by index. In the CSV an empty cell is a missing value, booleans
are ``true``/``false`` and floats are written in full precision (``repr``), so
:func:`read_table_csv` gives back the very numbers. The Parquet file
(:func:`table_parquet`, pyarrow) has one typed column each (``int64``,
``float64``, ``bool``, ``string``; missing values null), for
``dask.dataframe.read_parquet`` or ``pandas.read_parquet``.

A table written before the class columns (:data:`~hdc_pin.reachability.worker.CLASS_COLUMNS`)
existed still reads: its rows get None there.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from pathlib import Path

from ..exceptions import OutputError
from .worker import CLASS_COLUMNS, CLASSES, COLUMNS

NUMBER, INTEGER, TEXT = "number", "integer", "text"
#: The type of every column of a row, and whether it may be null.
ROW_TYPES = {
    "index": (INTEGER, False),
    "goal_x": (NUMBER, False),
    "goal_y": (NUMBER, False),
    "goal_z": (NUMBER, False),
    "distance": (NUMBER, False),
    "seed": (INTEGER, False),
    "reached": (bool, False),
    "error": (NUMBER, True),
    "segments": (INTEGER, True),
    "arc": (NUMBER, True),
    "evaluations": (INTEGER, True),
    "wall_time": (NUMBER, True),
    "stop": (TEXT, True),
    "mode": (TEXT, True),
    "attitude_deviation": (NUMBER, True),
    "failure": (TEXT, True),
    "plan": (TEXT, True),
    "class": (TEXT, False),
    "reason": (TEXT, True),
    "ik_distance": (NUMBER, True),
    "proven": (bool, True),
}


def of_type(value, kind) -> bool:
    """``value`` is a JSON value of the column type ``kind`` (a bool is not a number; numbers finite)."""
    if kind is bool:
        return isinstance(value, bool)
    if isinstance(value, bool):
        return False
    if kind == INTEGER:
        return isinstance(value, int)
    if kind == NUMBER:
        return isinstance(value, (int, float)) and math.isfinite(value)
    return isinstance(value, str)


def type_name(kind) -> str:
    """A column type in words (``a boolean``, ``an integer``, ...)."""
    return "a boolean" if kind is bool else "an integer" if kind == INTEGER else f"a {kind}"


def class_problem(row: dict) -> str | None:
    """Why the class columns of ``row`` are not a goal's classification (None if they are, or are absent)."""
    if "class" not in row:
        return None
    if row["class"] not in CLASSES:
        return f"has class = {row['class']!r}, not one of {', '.join(CLASSES)}"
    if (row["class"] == "reached") != (row.get("reached") is True):
        return f"has class = {row['class']!r} with reached = {row.get('reached')!r}"
    if (row["class"] == "failed") != (row.get("stop") == "failed"):
        return f"has class = {row['class']!r} with stop = {row.get('stop')!r}"
    if row.get("proven") is not None and row["class"] != "kinematically_unreachable":
        return f"has class = {row['class']!r} with proven = {row['proven']!r} (a proof is of an unreachable goal)"
    return None


def format_value(value) -> str:
    """One CSV cell: empty for None (or NaN), ``true``/``false``, floats in full precision."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def table_csv(rows: Iterable[dict]) -> str:
    """The results table as CSV text: the header :data:`~hdc_pin.reachability.worker.COLUMNS`, one line per row by index."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in sorted(rows, key=lambda r: r["index"]):
        writer.writerow([format_value(row.get(c)) for c in COLUMNS])
    return buffer.getvalue()


def _cell(path: Path, line: int, column: str, text: str):
    kind, nullable = ROW_TYPES[column]
    if text == "":
        if not nullable and column not in CLASS_COLUMNS:
            raise OutputError(path, f"line {line}: {column} is empty")
        return None
    try:
        if kind is bool:
            if text not in ("true", "false"):
                raise ValueError(text)
            return text == "true"
        if kind == INTEGER:
            return int(text)
        if kind == NUMBER:
            value = float(text)
            if not math.isfinite(value):
                raise ValueError(text)
            return value
    except ValueError:
        raise OutputError(path, f"line {line}: {column} = {text!r} is not {type_name(kind)}") from None
    return text


def read_table_csv(path: str | Path) -> list[dict]:
    """The rows of a ``results.csv``, typed as the map wrote them; the columns it lacks are None.

    A table of an older map (without ``class``, ``reason``, ``ik_distance``) reads too.

    Raises:
        OutputError: Not readable, a header without the first columns of the table
            (``index, goal_x, ...``), an unknown column, or a cell that is not of its column's type.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise OutputError(path, f"cannot read the results table ({e})") from None
    reader = csv.DictReader(io.StringIO(text))
    header = tuple(reader.fieldnames or ())
    base = tuple(c for c in COLUMNS if c not in CLASS_COLUMNS)
    unknown = [c for c in header if c not in COLUMNS]
    if header[: len(base)] != base or unknown:
        raise OutputError(path, f"is not a map's results table (header {', '.join(header[:4]) or 'empty'}...; expected {', '.join(base[:4])}...)")
    rows = []
    for line, raw in enumerate(reader, start=2):
        if None in raw or any(v is None for v in raw.values()):
            raise OutputError(path, f"line {line}: {len(header)} cells expected")
        row = dict.fromkeys(COLUMNS)
        row.update({column: _cell(path, line, column, value) for column, value in raw.items()})
        rows.append(row)
    return rows


def table_parquet(rows: Iterable[dict]) -> bytes:
    """The results table as a Parquet file (pyarrow): one typed, nullable column per :data:`COLUMNS`, rows by index."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {NUMBER: pa.float64(), INTEGER: pa.int64(), TEXT: pa.string(), bool: pa.bool_()}
    ordered = sorted(rows, key=lambda r: r["index"])
    schema = pa.schema([pa.field(c, types[ROW_TYPES[c][0]], nullable=True) for c in COLUMNS])
    columns = {c: [_parquet_value(row.get(c)) for row in ordered] for c in COLUMNS}
    buffer = io.BytesIO()
    pq.write_table(pa.table(columns, schema=schema), buffer)
    return buffer.getvalue()


def _parquet_value(value):
    return None if isinstance(value, float) and math.isnan(value) else value
