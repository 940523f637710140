"""generated/ is exactly what `make derive` produces from the current sources.

To accept a deliberate change: `make derive` (or `pytest --update-generated`), review the diff, commit.
"""

import filecmp
import os
import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_regeneration_is_byte_identical(tmp_path, request):
    env = dict(os.environ, PYTHONHASHSEED="0")
    out = ROOT / "generated" if request.config.getoption("--update-generated") else tmp_path
    subprocess.run([sys.executable, "-m", "derive", "--out", str(out)], cwd=ROOT, env=env, check=True,
                   capture_output=True)
    fresh = sorted(p.name for p in tmp_path.iterdir()) if out == tmp_path else None
    if fresh is None:
        return
    committed = sorted(p.name for p in (ROOT / "generated").iterdir())
    assert fresh == committed, "generated/ holds other files than `make derive` writes"
    _, mismatch, errors = filecmp.cmpfiles(tmp_path, ROOT / "generated", fresh, shallow=False)
    assert not mismatch and not errors, f"stale generated files (run `make derive`): {mismatch + errors}"


def test_stamped_hash_matches_inputs(tmp_path):
    r = subprocess.run([sys.executable, "-m", "derive", "--stale"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    # and the check can fail: a file stamped from other inputs is reported
    stale = tmp_path / "usps_dynamics.h"
    stale.write_text((ROOT / "generated" / "usps_dynamics.h").read_text().replace("Input hash: ", "Input hash: 0"))
    r = subprocess.run([sys.executable, "-m", "derive", "--stale", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 1 and "usps_dynamics.h" in r.stdout
