"""One name per setting in every interface: TOML, the CLI's --param, usps.simulate(...) and usps.Controller(...)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import usps
from usps import cli, spec
from usps.settings import scenarios
from usps.validate import UspsError


def test_every_declared_setting_resolves_by_its_name():
    for s in spec.SETTINGS:
        assert scenarios.resolve(s.name) == (s.table, s.key)
        if [t.key for t in spec.SETTINGS].count(s.key) == 1 and s.key not in scenarios.TOP_SETTINGS + \
                scenarios.GAIN_NAMES:
            assert scenarios.resolve(s.key) == (s.table, s.key)
    for name in spec.PARAMS + ("J",) + spec.INERTIA:
        assert scenarios.resolve(name) == ("params", name)


def test_a_shared_key_must_name_its_table():
    with pytest.raises(UspsError) as e:
        scenarios.resolve("seed")
    assert e.value.field == "seed" and "wind.seed or noise.seed" in e.value.rule
    with pytest.raises(UspsError, match="did you mean control_rate_hz"):
        scenarios.resolve("control_rate_h")
    with pytest.raises(UspsError, match="did you mean delay_periods"):
        scenarios.resolve("loop.delay_period")


def test_simulate_takes_the_flight_settings_as_keywords():
    """control_rate_hz=200 as a keyword flies what the TOML table [loop] flies."""
    kw = dict(duration=2.0, dt=0.001)
    by_keyword = usps.simulate("fig2a", control_rate_hz=200.0, delay_periods=1, **kw)
    sc = scenarios.override(scenarios.load("fig2a"), {"loop": {"control_rate_hz": 200.0, "delay_periods": 1}})
    by_table = usps.simulate(sc, **kw)
    assert by_keyword.config.loop == usps.Loop(200.0, 1) == by_table.config.loop
    assert np.array_equal(by_keyword.x, by_table.x)
    # and it is not the paper's ideal loop
    assert not np.array_equal(by_keyword.x, usps.simulate("fig2a", **kw).x)
    noisy = usps.simulate("fig2a", control_rate_hz=200.0, noise={"seed": 3, "position": 0.01}, **kw)
    assert noisy.config.noise.seed == 3 and noisy.config.noise.position == 0.01


def test_the_inertia_is_J_everywhere_and_its_axes_too():
    a = usps.simulate("fig2a", duration=1.0, J=(0.02, 0.0082, 0.0148)).config.params.J
    b = usps.simulate("fig2a", duration=1.0, Jxx=0.02).config.params.J
    assert a == b == (0.02, 0.0082, 0.0148)
    assert usps.Controller("fig2a", J=0.02).config.params.J == (0.02, 0.02, 0.02)
    assert usps.Controller("fig2a", Jyy=0.01).config.params.J == (0.01, 0.01, 0.0148)


def test_the_cli_param_takes_every_name(tmp_path, capsys):
    out = tmp_path / "r.csv"
    code = cli.main(["simulate", "--scenario", "fig2a", "--duration", "1", "--dt", "0.001", "--out", str(out),
                     "--param", "control_rate_hz=200", "--param", "noise.seed=2", "--param", "noise.position=0.01",
                     "--param", "J=0.02,0.0082,0.0148"])
    first = capsys.readouterr().err
    assert code == 0, first
    code = cli.main(["simulate", "--scenario", "fig2a", "--out", str(out), "--param", "wind.turbulence=dryen"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "wind.turbulence" in err and "did you mean dryden" in err


def test_settings_a_controller_cannot_apply_are_refused():
    with pytest.raises(UspsError) as e:
        usps.Controller("fig2a", control_rate_hz=200.0)
    assert e.value.field == "control_rate_hz" and "no effect on a Controller" in e.value.rule
    ctrl = usps.Controller("fig2a", kc1=3.0, m_p=0.25)
    assert ctrl.config.gains.kc1 == (3.0, 3.0, 3.0) and math.isclose(ctrl.config.params.m_p, 0.25)


def test_settings_table_in_the_docs_is_the_spec(request):
    """docs/settings.md is generated from the spec; --update-generated rewrites it."""
    import pathlib

    from usps.settings import flight

    path = pathlib.Path(__file__).resolve().parents[1] / "docs" / "settings.md"
    if request.config.getoption("--update-generated"):
        path.write_text(flight.settings_markdown())
    text = path.read_text()
    assert text == flight.settings_markdown(), "docs/settings.md is stale: pytest --update-generated -k settings_table"
    assert all(f"`{s.name}`" in text for s in spec.SETTINGS)
    assert [s.key for s in spec.settings_of("gains")] == list(spec.GAIN_VECTORS + spec.GAIN_SCALARS + spec.GAIN_FLAGS)
    assert [s.key for s in spec.settings_of("params")] == list(spec.PARAMS) + ["J"]
