"""`usps export-c DIR`: the C an integrator copies into an embedded build, flat in one folder.

The installed package carries generated/'s sources and headers and the firmware example under ``usps/c/``
(setup.py puts them there), so this needs no checkout. They compile standalone, C99, no heap:
``gcc -std=c99 -Wall -Wextra -Werror -c *.c`` (add ``-DUSPS_SINGLE_PRECISION`` for float).
"""

from __future__ import annotations

import pathlib
import shutil
from importlib import resources

from usps.validate import UspsError, short

# csrc/firmware/main.c under the name it has in the package (setup.py reads it from here)
EXAMPLE = "usps_firmware_example.c"


def sources() -> list[pathlib.Path]:
    """The files to export: the installed package's copy (usps is always installed, never run from src/)."""
    packaged = pathlib.Path(str(resources.files("usps") / "c"))
    if not packaged.is_dir():
        raise UspsError("export-c", "this installation carries no C sources (reinstall usps from a wheel or sdist)")
    return sorted(packaged.glob("*.[ch]"))


def export(folder: str | pathlib.Path) -> list[pathlib.Path]:
    """Copy the generated C and the example into ``folder`` (created if missing); returns the files written.

    Every file is named ``usps_*``: an export replaces an earlier export's files and nothing else.
    """
    out = pathlib.Path(folder)
    if out.exists() and not out.is_dir():
        raise UspsError("DIR", f"{short(str(out), 60)} is a file, not a folder")
    files = sources()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for path in files:
        target = out / path.name
        shutil.copyfile(path, target)
        written.append(target)
    return written
