"""Reading a user's table files (CSV or Parquet) with the checks every track format needs: the file
exists and parses, the required columns are there, the numeric ones hold finite numbers, and a
key (frame, id) is not repeated. Errors name the file, the column and the first bad line, and
are raised as the format's own error class, before any long work starts."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd


def read_table(
    path: Path,
    required: Sequence[str],
    error: type[Exception],
    schema: str,
    text_columns: Sequence[str] = (),
    missing_hint: str = "",
) -> pd.DataFrame:
    """Read ``path`` (``.csv`` or ``.parquet``) and check it.

    Args:
        path: the file.
        required: columns that must be present; all but ``text_columns`` must be finite numbers.
        error: the exception class to raise (a ``ValueError`` subclass of the format).
        schema: the schema's name, for the messages ("HighD tracks", ...).
        text_columns: required columns that hold text.
        missing_hint: appended to the message when the file does not exist.
    """
    if not path.is_file():
        raise error(f"{path}: missing{f' ({missing_hint})' if missing_hint else ''}")
    try:
        frame = pd.read_parquet(path) if path.suffix == ".parquet" else pd.read_csv(path)
    except Exception as err:  # empty file, bad quoting, not Parquet, ...
        kind = "Parquet" if path.suffix == ".parquet" else "CSV"
        raise error(f"{path}: not a readable {kind} file ({err})") from err
    missing = [c for c in required if c not in frame.columns]
    if missing:
        raise error(f"{path}: missing column(s) {', '.join(missing)} ({schema} schema)")
    for column in (c for c in required if c not in text_columns):
        if not pd.api.types.is_numeric_dtype(frame[column]):
            raise error(f"{path}: column {column} must be numeric, found {frame[column].dtype}")
        values = frame[column].to_numpy(dtype=float)
        bad = np.flatnonzero(~np.isfinite(values))
        if len(bad):
            what = (
                "empty (or NaN)" if np.isnan(values[bad[0]]) else f"not finite ({values[bad[0]]})"
            )
            raise error(
                f"{path}: column {column} is {what} in {len(bad)} row(s), first at "
                f"{row_name(path, bad[0])}; every value must be a finite number"
            )
    return frame


def row_name(path: Path, row: int, data_row: bool = True) -> str:
    """Where data row ``row`` (from 0) is in the file: a CSV line (the header is line 1), with the
    data row beside it if ``data_row``, or a Parquet row."""
    if path.suffix == ".parquet":
        return f"row {row}"
    return f"line {row + 2}" + (f" (data row {row})" if data_row else "")


def check_unique_rows(
    frame: pd.DataFrame,
    keys: Sequence[str],
    path: Path,
    error: type[Exception],
    what: str = "vehicle and frame",
) -> None:
    """One row per ``keys`` value: a repeated (frame, id) would give an agent two states."""
    repeated = np.flatnonzero(frame.duplicated(list(keys), keep="first").to_numpy())
    if len(repeated):
        row = frame.iloc[repeated[0]]
        same = np.logical_and.reduce([(frame[k] == row[k]).to_numpy() for k in keys])
        first = np.flatnonzero(same)[0]
        value = ", ".join(f"{k} {int(row[k])}" for k in keys)
        raise error(
            f"{path}: {len(repeated)} repeated ({', '.join(keys)}) row(s); the first is {value} "
            f"at {row_name(path, repeated[0], False)}, already given at {row_name(path, first, False)}; "
            "keep one "
            f"row per {what}"
        )
