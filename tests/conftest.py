import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
# derive/ is a top-level folder, not an installed package
sys.path.insert(0, str(ROOT))
# the installed usps (with its compiled extensions) first: derive/ would otherwise import the source tree's
import usps  # noqa: E402,F401


def pytest_addoption(parser):
    parser.addoption("--update-generated", action="store_true",
                     help="write the regenerated files into generated/ instead of comparing")
    parser.addoption("--update-goldens", action="store_true",
                     help="rewrite tests/goldens/ from the current code and print what changed")
