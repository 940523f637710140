"""The package's layers: every import in src/usps (function-level ones included) goes to the same or a lower layer,
the import graph has no cycle, and the curated public API resolves and is documented."""

from __future__ import annotations

import ast
import pathlib
import subprocess
import sys

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
# the layer of each module, by its dotted name's prefix (longest prefix wins)
LAYERS = {"usps.spec": 0, "usps.validate": 0, "usps.files": 0, "usps._version": 0, "usps.export_c": 0,
          "usps.settings": 1, "usps.convert": 1, "usps.px4": 1, "usps.core": 2, "usps._cusps": 2,
          "usps._cusps_single": 2,
          "usps.sim": 3, "usps.analysis": 4, "usps.cli": 5, "usps.firmware": 5, "usps.pil": 5, "usps.gym": 5,
          "usps.examples": 6,
          "usps": 6}


def layer(module: str) -> int:
    best = max((p for p in LAYERS if module == p or module.startswith(p + ".")), key=len)
    return LAYERS[best]


def modules() -> dict[str, pathlib.Path]:
    out = {}
    for path in sorted((SRC / "usps").rglob("*.py")):
        parts = path.relative_to(SRC).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def imports(module: str, path: pathlib.Path, known: set[str]) -> set[str]:
    """The usps modules one module imports, anywhere in it (a `from X import name` counts X.name when it is a
    module, X otherwise)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "usps"}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] != "usps":
                continue
            for a in node.names:
                out.add(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base)
    out.discard(module)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    known = set(mods) | {"usps._cusps", "usps._cusps_single"}
    return {m: imports(m, p, known) for m, p in mods.items()}


def test_imports_go_only_downward():
    wrong = [(m, i) for m, deps in graph().items() for i in deps if layer(i) > layer(m)]
    assert not wrong, "imports up the layers: " + ", ".join(f"{m} -> {i}" for m, i in wrong)


def test_no_import_cycles():
    g = graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(g.get(m, ())):
            if d in g and d != "usps" and state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d in g and d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m)


def test_the_checker_sees_a_function_level_cycle(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("def f():\n    from usps.settings import b\n")
    b.write_text("from usps.settings import a\n")
    known = {"usps.settings.a", "usps.settings.b"}
    assert imports("usps.settings.a", a, known) == {"usps.settings.b"}
    assert imports("usps.settings.b", b, known) == {"usps.settings.a"}
    assert layer("usps.settings.flight") == 1 and layer("usps.analysis.sweep") == 4 and layer("usps") == 6


def test_public_api_resolves_and_is_documented():
    import usps

    assert {"simulate", "Controller", "Waypoints", "UspsError", "Scenario", "sweep"} <= set(usps.__all__)
    for name in usps.__all__:
        value = getattr(usps, name)
        if name != "__version__":
            assert (getattr(value, "__doc__", None) or "").strip(), f"usps.{name} has no docstring"
    with pytest.raises(AttributeError):
        usps.no_such_name  # noqa: B018


def test_import_and_a_controller_step_stay_light():
    """An external loop imports usps and steps a Controller without matplotlib or pyarrow."""
    code = ("import sys, usps\nc = usps.Controller('fig2a')\nc.step(0.0, [0.0] * 16)\n"
            "print(sorted(m for m in ('matplotlib', 'pyarrow') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", r.stdout
