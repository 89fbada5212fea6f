"""Files on disk: run logs, numeric CSV tables, and writes that are never left half done.

* ``runlog``: the run-log CSV that simulator, tracker, rig runs and training exchange.
* ``table``: the one CSV reader/writer (vectorised, row-numbered errors).
* ``files``: atomic writes, byte-order marks.
"""
from .files import atomic_write_bytes, atomic_write_text
from .runlog import RunLog, RunLogAppender, RunLogError
from .table import TableError, read_table, write_table

__all__ = ["RunLog", "RunLogAppender", "RunLogError", "TableError", "atomic_write_bytes", "atomic_write_text",
           "read_table", "write_table"]
