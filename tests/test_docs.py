"""The README is the door and docs/ teaches: the site builds with --strict, the README's example runs, its links
resolve, and neither speaks as a diary (history belongs in CHANGELOG.md)."""

import os
import pathlib
import re
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
DIARY = re.compile(r"previous release|this release|release by release|measured this time|this session|not yet",
                   re.IGNORECASE)


def test_the_site_builds_strictly(tmp_path):
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
                       cwd=ROOT, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-3000:]
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    for name in ("usps.sim.controller.Controller", "usps.convert.payload_state", "usps.settings.trajectory.Waypoints"):
        assert f'id="{name}"' in api, name  # the API reference is rendered from the docstrings


def test_the_readme_is_short_and_its_links_resolve():
    assert len(README.splitlines()) <= 200
    for target in re.findall(r"\]\(([^)#]+)\)", README):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


@pytest.mark.parametrize("path", [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))], ids=lambda p: p.name)
def test_documentation_speaks_as_documentation(path):
    found = DIARY.findall(path.read_text())
    assert not found, f"{path.name}: {found} (history goes to CHANGELOG.md)"


def test_the_readme_example_runs(tmp_path):
    code = re.search(r"```python\n(.*?)```", README, re.S).group(1)
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.splitlines()[0].startswith("USPS_OK") and (tmp_path / "run.csv").exists()
