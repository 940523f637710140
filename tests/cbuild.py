"""Where the C sources are and the strict flags the project promises for them (the tests compile with these).

Tests call generated code through the one binding layer, usps.core.bindings.
"""

import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"
CSRC = ROOT / "csrc"
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Wshadow", "-Wfloat-equal", "-Wundef",
          "-Wmissing-prototypes", "-Wcast-qual", "-Werror"]
