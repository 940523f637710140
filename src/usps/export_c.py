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

EXAMPLE = "usps_firmware_example.c"


def sources() -> list[pathlib.Path]:
    """The files to export: the package's copy, or a checkout's generated/ when run from the source tree."""
    packaged = pathlib.Path(str(resources.files("usps") / "c"))
    if packaged.is_dir():
        return sorted(packaged.glob("*.[ch]"))
    root = pathlib.Path(__file__).resolve().parents[2]
    if (root / "generated" / "usps_sim.c").exists():
        return sorted((root / "generated").glob("*.[ch]")) + [root / "csrc" / "firmware" / "main.c"]
    raise UspsError("export-c", "this installation carries no C sources (reinstall usps from a wheel or sdist)")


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
        target = out / _name(path)
        shutil.copyfile(path, target)
        written.append(target)
    return written


def _name(path: pathlib.Path) -> str:
    return EXAMPLE if path.name == "main.c" else path.name
