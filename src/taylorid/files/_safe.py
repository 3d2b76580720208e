"""Reading and writing files safely: every path is hostile until checked.

Reads open only regular files (a FIFO would block forever, ``/dev/zero``
would read until memory runs out) and check the size before reading.
Writes go through a temporary file and a rename, so a failure at any point
leaves an existing file untouched; they refuse an output that is the same
file as an input, anything that is not a regular file or a new path, and
write-protected files; they keep an existing file's mode and create new files
by the umask, as ``open(path, "w")`` would.
"""

from __future__ import annotations

import hashlib
import io
import os
import stat
import tempfile
import threading
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..exceptions import DataError

__all__ = [
    "MAX_READ_BYTES",
    "OutputError",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_dir",
    "check_output_file",
    "check_readable",
    "figure_format",
    "file_sha256",
    "png_bytes",
    "save_figure",
]

#: Largest file a reader opens unless told otherwise (16 GiB).
MAX_READ_BYTES = 16 << 30

_KINDS = {
    stat.S_IFIFO: "a FIFO (named pipe)",
    stat.S_IFCHR: "a character device",
    stat.S_IFBLK: "a block device",
    stat.S_IFSOCK: "a socket",
    stat.S_IFDIR: "a folder",
}


class OutputError(DataError):
    """An output path that cannot or must not be written."""

    __module__ = "taylorid.files"  # where users import it from


def _kind(mode: int) -> str:
    return _KINDS.get(stat.S_IFMT(mode), "not a regular file")


def check_readable(
    path: str | Path, what: str = "data file", max_bytes: int = MAX_READ_BYTES
) -> Path:
    """Check that ``path`` is a regular file of at most ``max_bytes``; return it as a `Path`.

    Raises `FileNotFoundError` for a missing path and `DataError` for a folder,
    FIFO, device or socket (symbolic links are followed), or a file too large.

    Examples
    --------
    >>> check_readable("/dev/null")
    Traceback (most recent call last):
    ...
    taylorid.exceptions.DataError: /dev/null is a character device, not a regular data file.
    """
    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} not found: {path}") from None
    except OSError as exc:
        raise DataError(f"cannot read {what} {path}: {exc.strerror}.") from None
    if not stat.S_ISREG(st.st_mode):
        raise DataError(f"{path} is {_kind(st.st_mode)}, not a regular {what}.")
    if st.st_size > max_bytes:
        raise DataError(
            f"{path} is {st.st_size / 2**20:.0f} MiB; this reader takes {what}s up to "
            f"{max_bytes / 2**20:.0f} MiB."
        )
    if not os.access(path, os.R_OK):
        raise DataError(f"{path}: permission denied (cannot read the {what}).")
    return path


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a regular file, in hex."""
    h = hashlib.sha256()
    with open(check_readable(path, "file"), "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_UMASK_LOCK = threading.Lock()


def _umask() -> int:
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def check_output_file(path: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """Refuse ``path`` as an output now, before any work, for what `atomic_write_bytes` refuses.

    Returns the file a write would replace (symbolic links followed).
    """
    return _target(path, inputs)[0]


def _target(path: str | Path, inputs: Iterable[str | Path]) -> tuple[Path, int]:
    """The file a write really replaces (links followed) and the mode to give it."""
    if str(path) == "":
        raise OutputError("the output path is empty.")
    if str(path).endswith(os.sep) or Path(path).is_dir():
        raise OutputError(f"cannot write {path}: it names a folder; give a file path.")
    path = Path(os.path.realpath(path))
    parent = path.parent
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: the folder {parent} does not exist.")
    for src in inputs:
        try:
            if os.path.samefile(src, path):
                raise OutputError(
                    f"refusing to write {path}: it is the input file {src}; choose another "
                    f"output path."
                )
        except FileNotFoundError:
            continue
    try:
        st = path.stat()
    except FileNotFoundError:
        st = None
    if st is not None:
        if not stat.S_ISREG(st.st_mode):
            raise OutputError(
                f"refusing to write {path}: it is {_kind(st.st_mode)}, not a regular file."
            )
        if not st.st_mode & 0o222:
            raise OutputError(f"refusing to write {path}: the file is write-protected.")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write {path}: the folder {parent} is not writable.")
    mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_umask()
    return path, mode


def atomic_write_bytes(path: str | Path, data: bytes, *, inputs: Iterable[str | Path] = ()) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename.

    A failure at any point leaves an existing ``path`` untouched. Refuses
    (`OutputError`, one line) an empty path, a path that is one of ``inputs``,
    a folder, device, FIFO or socket, a write-protected file, and a folder that
    does not exist or cannot be written. A symbolic link is followed: its
    target is replaced, the link stays. An existing file keeps its mode; a new
    one gets ``0o666`` less the umask.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "a.txt"
    >>> atomic_write_bytes(p, b"hello")
    >>> p.read_bytes()
    b'hello'
    >>> atomic_write_bytes(p, b"x", inputs=[p])
    Traceback (most recent call last):
    ...
    taylorid.files.OutputError: refusing to write ... it is the input file ...
    """
    target, mode = _target(path, inputs)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def atomic_write_text(path: str | Path, text: str, *, inputs: Iterable[str | Path] = ()) -> None:
    """`atomic_write_bytes` of ``text`` encoded as UTF-8."""
    atomic_write_bytes(path, text.encode("utf-8"), inputs=inputs)


def png_bytes(fig: Any, dpi: int = 90, fmt: str = "png") -> bytes:
    """A Matplotlib figure as PNG bytes (or ``fmt``: ``"pdf"``, ``"svg"``)."""
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    return buf.getvalue()


#: Figure formats by file suffix: what a ``--plot`` path may end in.
FIGURE_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}


def figure_format(path: str | Path) -> str:
    """The figure format a path's suffix names; refused with one line if none.

    Checked before any work, with the other output checks.
    """
    fmt = FIGURE_FORMATS.get(Path(path).suffix.lower())
    if fmt is None:
        raise OutputError(
            f"{Path(path).name}: a figure is written as .png, .pdf or .svg; "
            f"{Path(path).suffix or 'no suffix'!r} names none of them."
        )
    return fmt


def save_figure(fig: Any, path: str | Path, *, inputs: Iterable[str | Path] = ()) -> None:
    """Write a Matplotlib figure in the format of ``path``'s suffix with `atomic_write_bytes`."""
    atomic_write_bytes(path, png_bytes(fig, fmt=figure_format(path)), inputs=inputs)


def check_output_dir(path: str | Path) -> Path:
    """Create the output folder ``path`` if needed; refuse a path that is not a folder.

    Checked before any work is done, so a bad ``--out`` fails at once, not
    after a long run.
    """
    if str(path) == "":
        raise OutputError("the output folder is empty.")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"--out {path} exists and is not a folder; give a folder path.")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the output folder {path}: {exc.strerror}.") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write into the output folder {path}: permission denied.")
    return path
