"""Output files that are either complete or absent: write to a temporary name beside the target, then rename.

An interrupted or failed write (Ctrl-C, a full disk) never replaces a good file with a truncated one, and
the error names the file it was writing.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
from collections.abc import Callable, Iterator
from typing import IO, Any

from usps.validate import UspsError, short

# what every function that writes a file takes as its path
PathLike = str | os.PathLike[str]
# what a long job (report, sweep, animation) reports its progress to: (done, total)
Progress = Callable[[int, int], None]


class OutputError(UspsError):
    """An output file could not be written (the message names it)."""


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[pathlib.Path]:
    """Yields a temporary path beside ``path``; on success it is renamed onto ``path``, otherwise removed."""
    if isinstance(path, bool) or not isinstance(path, (str, os.PathLike)) or not str(path):
        raise UspsError("path", f"must be a file path, got {short(path)}")
    path = pathlib.Path(path)
    if not path.name or path.is_dir():
        raise UspsError("path", f"{short(str(path), 60)} is a folder: give a file name")
    # the suffix is kept: writers that pick the format by extension (Pillow, matplotlib) still see it
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        raise OutputError(str(path), f"could not be written: {e.strerror or e}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


@contextlib.contextmanager
def atomic_open(path: PathLike, mode: str = "w", **kw: Any) -> Iterator[IO[Any]]:
    """open() of a temporary file that becomes ``path`` only when the block completes."""
    with atomic_path(path) as tmp, open(tmp, mode, **kw) as f:
        yield f


def write_text(path: PathLike, text: str) -> None:
    with atomic_open(path, "w") as f:
        f.write(text)
