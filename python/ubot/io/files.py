"""Writing files so that a reader never sees half of one, and nothing is overwritten unasked.

* ``atomic_write_text`` / ``atomic_write_bytes``: a temporary file in the target's folder,
  fsync, then published in one step: a reader sees no file (or the old one) or the whole
  new one.  With ``overwrite=False`` the publishing step itself refuses an existing file
  (a hard link, which fails if the name is taken), so a file that appears while the
  command works is not lost either.
* ``check_outputs``: refuse, before any work, outputs that exist (unless the user asked
  to replace them with ``--force``).
* Temporary files are named ``.NAME.PID.XXXX.tmp``; one left behind by a killed process is
  removed by the next write to the same name.
* ``strip_bom``: UTF-8 text with or without a byte-order mark (Excel and Notepad add one).
"""
from __future__ import annotations

import errno
import os
import re
import tempfile
from pathlib import Path

BOM = "\ufeff"


class OutputExistsError(FileExistsError):
    """An output file exists and the user did not ask to replace it."""


def check_outputs(paths, force: bool = False) -> None:
    """Raise ``OutputExistsError`` (one line) for the first of ``paths`` that exists,
    unless ``force``; a folder is never taken for a file."""
    for p in map(Path, paths):
        if p.is_dir():
            raise OutputExistsError(f"{p}: is a folder, not an output file")
        if p.exists() and not force:
            raise OutputExistsError(f"{p}: exists already (use --force to replace it)")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def remove_stale_temps(path: Path) -> None:
    """Delete ``.NAME.PID.*.tmp[SUFFIX]`` files beside ``path`` whose writing process is gone."""
    pat = re.compile(r"^\." + re.escape(path.name) + r"\.(\d+)\.[^.]+\.tmp(\.\w+)?$")
    try:
        entries = list(os.scandir(path.parent))
    except OSError:
        return
    for e in entries:
        m = pat.match(e.name)
        if m and int(m.group(1)) != os.getpid() and not _pid_alive(int(m.group(1))):
            try:
                os.unlink(e.path)
            except OSError:
                pass


def temp_beside(path: str | os.PathLike, keep_suffix: bool = False) -> tuple:
    """(fd, temp path) of a new temporary file in ``path``'s folder, named so that the next
    write of ``path`` can tell it is stale once its process is gone; ``keep_suffix`` ends
    the name with ``path``'s suffix (video writers choose the container by it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(path)
    return tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp" + (path.suffix if keep_suffix else ""),
                            dir=path.parent)


def publish(tmp: str | os.PathLike, path: str | os.PathLike, overwrite: bool = True) -> None:
    """Move a finished temporary file to ``path`` in one step.  ``overwrite=False``
    refuses an existing ``path`` at that very moment (a hard link fails if the name is
    taken), so nothing that appeared meanwhile is replaced."""
    if overwrite:
        os.replace(tmp, path)
        return
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise OutputExistsError(f"{path}: exists already (use --force to replace it)") from None
    except OSError as e:  # a file system without hard links: check, then rename
        if e.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.ENOSYS):
            raise
        check_outputs([path])
        os.replace(tmp, path)
        return
    os.unlink(tmp)


def atomic_write_bytes(path: str | os.PathLike, data: bytes, overwrite: bool = True) -> None:
    """Write ``data`` to ``path``: readers see the old file (or none) or the whole new one.

    ``overwrite=False`` refuses an existing ``path`` with ``OutputExistsError``.
    """
    fd, tmp = temp_beside(path)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, path, overwrite)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str, overwrite: bool = True) -> None:
    """``atomic_write_bytes`` of UTF-8 text (newlines written as given)."""
    atomic_write_bytes(path, text.encode("utf-8"), overwrite)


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
