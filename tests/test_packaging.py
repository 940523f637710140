"""A user's path without the repository: sdist and wheel built from a plain copy of the tree (no .git), the
manylinux wheel installed into a fresh venv (its dependencies from the registry, as a user gets them) running a
simulation and exporting the C, which compiles standalone; `derive --stale` with no SymPy installed."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys
import tarfile
import venv
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]


def plain_copy(dest: pathlib.Path) -> pathlib.Path:
    """The tree as a user downloads it: the repository's files (committed and new), no .git, no build output."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            capture_output=True, check=True).stdout.decode().split("\0")
    for name in filter(None, listed):
        if (ROOT / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, dest / name)
    assert not (dest / ".git").exists()
    return dest


def fresh_venv(path: pathlib.Path) -> pathlib.Path:
    venv.create(path, with_pip=True)
    return path / "bin" / "python"


@pytest.fixture(scope="module")
def dist(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    tree = plain_copy(tmp_path_factory.mktemp("tree"))
    r = subprocess.run(["make", "wheel", f"PYTHON={sys.executable}"], cwd=tree, capture_output=True, text=True)
    assert r.returncode == 0, (r.stdout + r.stderr)[-3000:]
    return tree / "dist"


@pytest.mark.slow
def test_the_sdist_carries_what_the_wheel_is_built_from(dist: pathlib.Path) -> None:
    (sdist,) = dist.glob("usps-*.tar.gz")
    names = {n.split("/", 1)[1] for n in tarfile.open(sdist).getnames() if "/" in n}
    generated = {p.relative_to(ROOT).as_posix() for p in (ROOT / "generated").iterdir()}
    assert generated <= names, sorted(generated - names)[:5]
    assert {"LICENSE", "csrc/usps_packed.h", "csrc/firmware/main.c", "derive/model.py", "setup.py"} <= names


@pytest.mark.slow
def test_the_manylinux_wheel_runs_and_exports_c_in_a_fresh_venv(dist: pathlib.Path,
                                                                tmp_path: pathlib.Path) -> None:
    (wheel,) = (dist / "wheelhouse").glob("usps-*manylinux*.whl")
    assert "usps/c/usps_sim.c" in zipfile.ZipFile(wheel).namelist()
    py = fresh_venv(tmp_path / "venv")
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(wheel)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    usps = str(py.parent / "usps")
    work = tmp_path / "elsewhere"  # no checkout around: nothing may be found by walking up from here
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(list(args), cwd=work, env=env, capture_output=True, text=True)

    r = run(usps, "simulate", "--scenario", "fig2a", "--duration", "1", "--out", "run.csv")
    assert r.returncode == 0 and "101 samples" in r.stderr, r.stderr
    assert len((work / "run.csv").read_text().splitlines()) == 102  # the header and 101 samples
    # the main job with no extras: the figures, an animation, a sweep (matplotlib and pyarrow are dependencies)
    for args in (["report", "--out", "report"], ["animate", "--scenario", "fig2a", "--duration", "2", "--out", "a.gif"],
                 ["sweep", "--scenario", "fig2a", "--n", "4", "--duration", "2", "--out", "sweep"]):
        r = run(usps, *args)
        assert r.returncode == 0 and "Traceback" not in r.stderr, (args, r.stderr[-2000:])
    assert (work / "report" / "fig2.png").exists() and (work / "a.gif").exists()
    assert (work / "sweep" / "summary.json").exists()
    r = run(usps, "sweep", "--scenario", "fig2a", "--n", "4", "--engine", "dask", "--out", "sweep2")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "usps[dask]" in r.stderr, r.stderr  # an extra named
    r = run(usps, "export-c", "c")
    assert r.returncode == 0, r.stderr
    sources = sorted((work / "c").glob("*.c"))
    assert len(sources) == len(list((ROOT / "generated").glob("*.c"))) + 1  # and the example
    for precision in ([], ["-DUSPS_SINGLE_PRECISION"]):
        r = run("gcc", *STRICT, *precision, *map(str, sources), "-lm", "-o", "example")
        assert r.returncode == 0, r.stderr[-2000:]
        r = run("./example")
        assert r.returncode == 0 and "run: status 0 (ok) stop_step 6000" in r.stdout, r.stdout
    r = run(str(py), "-m", "usps.firmware")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "needs the repository" in r.stderr, r.stderr


@pytest.mark.slow
def test_the_sdist_installs_into_a_fresh_venv(dist: pathlib.Path, tmp_path: pathlib.Path) -> None:
    (sdist,) = dist.glob("usps-*.tar.gz")
    py = fresh_venv(tmp_path / "venv")
    r = subprocess.run([str(py), "-m", "pip", "install", "--quiet", str(sdist)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    code = "import usps; r = usps.simulate('fig2a', 'pd', duration=1.0); print(r.status_name)"
    r = subprocess.run([str(py), "-c", code], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.strip() == "USPS_OK", r.stderr[-2000:]


def test_derive_stale_needs_no_sympy(tmp_path: pathlib.Path) -> None:
    bare = tmp_path / "bare"
    venv.create(bare, with_pip=False)  # the standard library and nothing else
    r = subprocess.run([str(bare / "bin" / "python"), "-m", "derive", "--stale"], cwd=ROOT, capture_output=True,
                       text=True, env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})
    assert "Traceback" not in r.stderr, r.stderr
    assert r.returncode == 0 and "up to date" in r.stdout, r.stdout + r.stderr
