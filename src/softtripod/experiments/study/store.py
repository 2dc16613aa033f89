"""The results table of a study: Parquet files written so that a kill loses nothing finished.

Rows are written as they come, each batch as its own small Parquet file in ``DIR/parts/``
(written to a temporary name, then renamed: a file is either whole or absent), so that a study
killed at any moment keeps every run that had finished. :meth:`ResultStore.compact` merges the
parts into ``DIR/results.parquet`` (again through a temporary file) when the study ends. Reading
takes ``results.parquet`` and every part, keeping the last row of a run id; a run id met again
is thereby never counted twice, even if a kill fell between the merge and the removal of its parts.

Nothing is merged unchecked: a file whose columns or types are not the results table's (another
program's Parquet, an older format) is refused with its name, and so is a run id that two files
give different rows (a part copied in from another study directory).
"""

from __future__ import annotations

import os
import secrets
import time
from pathlib import Path

from ...errors import DataFileError
from .runs import ROW_COLUMNS

__all__ = ["ResultStore"]

_SCHEMA = None


def _schema():
    global _SCHEMA
    if _SCHEMA is None:
        import pyarrow as pa

        from ..manifest import METRICS
        from .factors import FACTORS

        types = {"run_id": pa.string(), "scenario": pa.string(), "controller": pa.string(),
                 "seed": pa.int64(), "plant": pa.string(), "duration_s": pa.float64(),
                 "success": pa.bool_(), "wall_s": pa.float64(), "cpu_s": pa.float64(),
                 "error": pa.string()}
        for name, factor in FACTORS.items():
            types[name] = pa.string() if factor.lower is None else pa.float64()
        for name in METRICS:
            types[name] = pa.float64()
        _SCHEMA = pa.schema([(name, types[name]) for name in ROW_COLUMNS])
    return _SCHEMA


class ResultStore:
    """The Parquet results of one study directory.

    Parameters
    ----------
    out_dir : str or Path
        The study's output directory (``results.parquet`` and ``parts/`` inside).
    """

    def __init__(self, out_dir):
        self.out_dir = Path(out_dir)
        self.parts_dir = self.out_dir / "parts"
        self.path = self.out_dir / "results.parquet"

    def _write(self, table, path: Path) -> None:
        import pyarrow.parquet as pq

        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()

    def append(self, rows: list[dict]) -> None:
        """Write ``rows`` (dicts with the keys of :data:`ROW_COLUMNS`) as one new part file.

        Parameters
        ----------
        rows : list of dict
            Finished runs.
        """
        if not rows:
            return
        import pyarrow as pa

        self.parts_dir.mkdir(parents=True, exist_ok=True)
        table = pa.Table.from_pylist([{k: row.get(k) for k in ROW_COLUMNS} for row in rows],
                                     schema=_schema())
        name = f"part-{time.time_ns():020d}-{secrets.token_hex(3)}.parquet"
        self._write(table, self.parts_dir / name)

    def _files(self) -> list[Path]:
        parts = sorted(self.parts_dir.glob("part-*.parquet")) if self.parts_dir.exists() else []
        return ([self.path] if self.path.exists() else []) + parts

    def read(self):
        """Every stored row as a ``pyarrow.Table`` (the last row of each run id)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables, origin = [], []
        for path in self._files():
            try:
                schema = pq.read_schema(path)
            except (OSError, ValueError, pa.ArrowException) as exc:
                raise DataFileError(f"{path}: not a readable results file ({exc})") from exc
            if not schema.remove_metadata().equals(_schema()):
                theirs = {f.name: str(f.type) for f in schema}
                ours = {f.name: str(f.type) for f in _schema()}
                diff = sorted(set(theirs.items()) ^ set(ours.items()))
                raise DataFileError(f"{path}: not a results file of this version (its columns "
                                    f"differ: {', '.join(f'{n} {t}' for n, t in diff[:4])}); "
                                    f"move it out of {self.out_dir}")
            try:
                table = pq.read_table(path, schema=_schema())
            except (OSError, ValueError, pa.ArrowException) as exc:
                raise DataFileError(f"{path}: not a readable results file ({exc})") from exc
            tables.append(table)
            origin += [path] * table.num_rows
        if not tables:
            return _schema().empty_table()
        table = pa.concat_tables(tables)
        ids = table.column("run_id").to_pylist()
        last = {rid: i for i, rid in enumerate(ids)}
        if len(last) == len(ids):
            return table
        rows = table.to_pylist()
        for i, rid in enumerate(ids):
            j = last[rid]
            if i != j and rows[i] != rows[j]:
                raise DataFileError(f"{origin[j]}: run {rid} has another row in {origin[i]}; "
                                    f"the results of two studies are mixed in {self.out_dir}")
        return table.take(sorted(last.values()))

    def to_pandas(self):
        """:meth:`read` as a ``pandas.DataFrame``."""
        return self.read().to_pandas()

    def finished_ids(self) -> set[str]:
        """Run ids that have a row (failed runs included)."""
        return set(self.read().column("run_id").to_pylist())

    def compact(self) -> None:
        """Merge the parts into ``results.parquet`` and remove them."""
        parts = self._files()[int(self.path.exists()):]
        if not parts:
            return
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._write(self.read(), self.path)
        for part in parts:
            part.unlink(missing_ok=True)
