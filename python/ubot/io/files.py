"""Writing files so that a reader never sees half of one, and reading text as users save it.

* ``atomic_write_text`` / ``atomic_write_bytes``: a temporary file in the target's folder,
  fsync, then ``os.replace``: a reader sees the old file or the whole new one.
* ``read_text``: UTF-8 with or without a byte-order mark (Excel and Notepad add one).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

BOM = "\ufeff"


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the whole new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """``atomic_write_bytes`` of UTF-8 text (newlines written as given)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def strip_bom(text: str) -> str:
    return text[1:] if text.startswith(BOM) else text


def per_robot_path(out: str, robot: int, many: bool) -> Path:
    """Output path of one robot's file: ``{robot}`` in ``out`` is replaced by its number;
    else, with several robots, ``<stem>_robot<N><suffix>``."""
    if "{robot}" in out:
        return Path(out.replace("{robot}", str(robot)))
    if not many:
        return Path(out)
    p = Path(out)
    return p.with_name(f"{p.stem}_robot{robot}{p.suffix or '.csv'}")
