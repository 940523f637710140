"""generated/ is exactly what `make derive` produces from the current sources.

To accept a deliberate change: `make derive` (or `pytest --update-generated`, which also deletes files no
longer generated), review the diff, commit.
"""

import difflib
import os
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
GENERATED = ROOT / "generated"

def first_difference(fresh_dir, committed_dir, names):
    """A unified diff of the first file that differs, or None."""
    for name in names:
        a, b = (committed_dir / name).read_text(), (fresh_dir / name).read_text()
        if a != b:
            diff = difflib.unified_diff(a.splitlines(True), b.splitlines(True), f"generated/{name} (committed)",
                                        f"generated/{name} (regenerated)", n=2)
            return "".join(list(diff)[:80])
    return None


@pytest.mark.slow
def test_regeneration_is_byte_identical(tmp_path, request):
    env = dict(os.environ, PYTHONHASHSEED="0")
    update = request.config.getoption("--update-generated")
    out = GENERATED if update else tmp_path
    r = subprocess.run([sys.executable, "-m", "derive", "--out", str(out)], cwd=ROOT, env=env, capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    if update:
        return
    fresh = sorted(p.name for p in tmp_path.iterdir())
    committed = sorted(p.name for p in GENERATED.iterdir())
    assert fresh == committed, (f"generated/ holds other files than `make derive` writes: missing "
                                f"{sorted(set(fresh) - set(committed))}, extra {sorted(set(committed) - set(fresh))}")
    diff = first_difference(tmp_path, GENERATED, fresh)
    assert diff is None, "stale generated files (run `make derive`):\n" + diff


def test_first_difference_shows_a_unified_diff(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x.h").write_text("same\nold\n")
    (b / "x.h").write_text("same\nnew\n")
    diff = first_difference(b, a, ["x.h"])
    assert "-old" in diff and "+new" in diff and "generated/x.h" in diff
    assert first_difference(a, a, ["x.h"]) is None


def test_derive_deletes_files_no_longer_generated(tmp_path):
    from derive.__main__ import generated_files

    (tmp_path / "usps_gone.c").write_text("/* a kernel that no longer exists */\n")
    (tmp_path / "notes.txt").write_text("not a generated file\n")
    assert [p.name for p in generated_files(tmp_path)] == ["usps_gone.c"]


def test_stamped_hash_matches_inputs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "derive", "--stale"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    # and the check can fail, for C and for the paper-check outputs alike: a file stamped from other inputs
    for name in ("usps_dynamics.h", "PAPER_CHECK.md", "paper_check.json"):
        stale = tmp_path / name
        stale.write_text((GENERATED / name).read_text().replace("Input hash: ", "Input hash: 0"))
    r = subprocess.run([sys.executable, "-m", "derive", "--stale", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 1
    assert all(n in r.stdout for n in ("usps_dynamics.h", "PAPER_CHECK.md", "paper_check.json")), r.stdout
