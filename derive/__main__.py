"""`python -m derive [--out DIR]`: the whole pipeline behind `make derive`.

1. derive the model and judge the paper (generated/paper_check.json, PAPER_CHECK.md);
2. emit the CasADi dynamics (one generated/usps_<function>.{c,h} each, usps_dynamics.h includes them all)
   and the precision header;
3. emit the controller kernels (CasADi) and the controller and simulator API (Jinja templates);
4. copy the hand-written runtime (csrc/runtime/: simulator loop, actuators, estimators) beside them.

`--stale` only compares the input hash stamped in generated/ with the current one.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import re
import sys
import time
from typing import Any

from derive import provenance

GENERATED = provenance.ROOT / "generated"


def render(template: str, **context: Any) -> str:
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(provenance.DERIVE / "templates"),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template(template).render(**context)


def paper_outputs() -> dict[str, str]:
    import sympy as sp

    from derive import check, model

    items = check.paper_check()
    public = [{k: v for k, v in it.items() if not k.startswith("_")} for it in items]
    errata = [it for it in items if it["status"] == "erratum"]
    A, B = model.hover_linearisation()
    M = model.mass_matrix()
    md = render(
        "PAPER_CHECK.md.j2",
        banner=" ".join(provenance.banner_lines("derive/check.py, derive/paper.py, derive/model.py")),
        items=items, errata=errata, n_items=len(items), n_match=len(items) - len(errata), n_erratum=len(errata),
        M=check.latex(M), C=check.latex(model.coriolis_matrix()), G=check.latex(model.gravity_vector()),
        S=check.latex(model.schur_complement()), detM=check.latex(sp.factor(sp.trigsimp(M.det(method="berkowitz")))),
        W=check.latex(model.body_rate_matrix()), Pi=check.latex(model.euler_rate_matrix()), A=check.latex(A),
        B=check.latex(B),
    )
    data = {"generated_by": " ".join(provenance.banner_lines("derive/check.py, derive/paper.py, derive/model.py")),
            "items": public}
    return {"paper_check.json": json.dumps(data, indent=1, ensure_ascii=False) + "\n", "PAPER_CHECK.md": md}


DYNAMICS_SOURCE = ("derive/dynamics.py, derive/actuators.py, derive/aero.py, derive/wind.py, derive/estimators.py, "
                   "derive/swing.py, derive/tether.py, derive/px4.py, derive/model.py")


def dynamics_outputs() -> dict[str, str]:
    """One file per dynamics function (usps_<name>.c/.h, documented), and usps_dynamics.h including every header."""
    from derive import actuators, aero, codegen, dynamics, estimators, px4, swing, tether, wind

    files, headers = {}, []
    for f, doc in dynamics.functions() + actuators.functions() + aero.functions() + wind.functions() + \
            estimators.functions() + swing.functions() + tether.functions() + px4.functions():
        files.update(codegen.generate([f], f.name(), f.name(), DYNAMICS_SOURCE, doc=codegen.function_doc(f, doc)))
        headers.append(f.name() + ".h")
    files["usps_dynamics.h"] = render("usps_dynamics.h.j2", banner=provenance.c_banner(DYNAMICS_SOURCE),
                                      headers=headers)
    return files


def precision_header() -> dict[str, str]:
    from derive import codegen, fastmath

    return {name: render(name + ".j2", banner=provenance.c_banner(f"derive/templates/{name}.j2"), math=codegen._MATH,
                         **fastmath.context()) for name in ("usps_real.h", "usps_math.c")}


def c_api_context() -> Any:
    """What the C templates need, all of it read from spec.py and the kernels themselves."""
    from derive import controllers, px4
    from usps import spec

    by_key = controllers.kernels()
    by_equation: dict[int, list[tuple[str, ...]]] = {}
    for (equation, saturation, limited), (step, command, position) in by_key.items():
        if not limited:  # (saturation, its kernels, then the same with [limits])
            lim = [f.name() for f in by_key[(equation, saturation, True)]]
            by_equation.setdefault(equation, []).append((saturation, step.name(), command.name(), position.name(),
                                                         *lim))
    table = [{"enum": "USPS_CTRL_" + c.enum, "equation": c.equation, "payload": c.has_payload,
              "doc": f"({c.equation}) {c.name}", "kernels": by_equation[c.equation]} for c in spec.CONTROLLERS]
    k0, inner = next(iter(by_key.values()))[1], controllers.attitude_kernel()
    command_out = [(k0.name_out(i), k0.size1_out(i)) for i in range(k0.n_out())]
    torque_out = [(inner.name_out(i), inner.size1_out(i)) for i in range(inner.n_out())]
    log_fields = [(name, s.start, s.stop - s.start) for name, s in spec.log_slices().items()]
    return by_key, inner, dict(
        payload_state=spec.PAYLOAD_STATE, uav_state=spec.UAV_STATE, n_payload=spec.N_PAYLOAD_STATE,
        n_uav=spec.N_UAV_STATE, n_chibar=spec.N_CHIBAR, n_swing_cov=spec.N_SWING_COV, n_log=spec.N_LOG,
        n_reference=spec.N_REFERENCE,
        n_gains=spec.N_GAINS, limits=spec.LIMITS, n_limits=spec.N_LIMITS, limited_bits=spec.LIMITED_BITS,
        tilt_max_limit=spec.TILT_MAX_LIMIT, statuses=spec.STATUS, controllers=table, saturations=spec.SATURATIONS,
        gain_vectors=spec.GAIN_VECTORS, gain_scalars=spec.GAIN_SCALARS, gain_flags=spec.GAIN_FLAGS,
        reference=spec.REFERENCE,
        reference_yaw=spec.REFERENCE_YAW, command_out=command_out, torque_out=torque_out,
        control_out=command_out + torque_out, attitude_kernel=inner.name(), log_fields=log_fields,
        swing_limit=spec.SWING_LIMIT, pitch_limit=spec.PITCH_LIMIT, params=spec.PARAMS,
        paper_params=spec.PAPER_PARAMS, paper_gains=spec.PAPER_GAINS, fig2_target=spec.FIG2_TARGET,
        trajectory_vectors=spec.TRAJECTORY_VECTORS, trajectory_scalars=spec.TRAJECTORY_SCALARS,
        rotors=spec.ROTORS, n_rotors=spec.N_ROTORS, quad=spec.QUAD, max_segments=spec.MAX_SEGMENTS,
        max_delay=spec.MAX_DELAY,
        random_channels=spec.RANDOM_CHANNELS, dryden_min_altitude=spec.DRYDEN_MIN_ALTITUDE,
        dryden_min_airspeed=spec.DRYDEN_MIN_AIRSPEED,
        waypoint_degree=spec.WAYPOINT_DEGREE, yaw_degree=spec.YAW_DEGREE,
        px4_mix=px4.mix_literals(), tether_events=spec.TETHER_EVENTS, event_time_tol=spec.EVENT_TIME_TOL,
    )


_C_TYPES = {"real": "usps_real", "int": "int", "seed": "uint64_t", "bool": "int", "vector": "usps_real[3]",
            "choice": "int"}


def flight_fields() -> list[tuple[str, str, str]]:
    """usps_flight's fields (C type, name, doc) from spec.SETTINGS (the ones C takes as they are) and
    spec.FLIGHT_DERIVED, in spec.FLIGHT_ORDER."""
    from usps import spec

    out = []
    for table in spec.FLIGHT_ORDER:
        out += [(ctype, name, doc) for t, name, ctype, doc in spec.FLIGHT_DERIVED if t == table]
        for s in spec.settings_of(table):
            if s.c is not None and "." not in s.c:
                what = f"index in ({', '.join(s.choices)})" if s.kind == "choice" else s.unit
                out.append((_C_TYPES[s.kind], s.c, f"{s.name}: " + (f"{what}, " if what else "") + s.doc))
    return [(ctype.split("[")[0], name + ("[" + ctype.split("[")[1] if "[" in ctype else ""), doc)
            for ctype, name, doc in out]


def flight_choices() -> list[tuple[str, int]]:
    """(USPS_<FIELD>_<CHOICE>, index) of every choice a usps_flight field takes as it is."""
    from usps import spec

    return [(f"USPS_{s.c.upper()}_{choice.upper().replace('-', '_')}", i) for s in spec.SETTINGS
            if s.kind == "choice" and s.c is not None and "." not in s.c for i, choice in enumerate(s.choices)]


def flight_checks() -> tuple[list[str], list[str]]:
    """What C can check of each field a setting fills as it is, whatever the table: finite, and its range where
    a zero field (the table off) is inside it; the rules of an on table stay with the C that implements it."""
    from usps import spec

    finite, ranges = [], []
    for s in spec.SETTINGS:
        if s.c is None or "." in s.c:
            continue
        field = f"f->{s.c}"
        if s.kind == "real":
            finite.append(f"!usps_isfinite({field})")
            if s.minimum is not None and not s.strict:
                ranges.append(f"{field} < USPS_R({float(s.minimum)!r})")
            if s.maximum is not None:
                ranges.append(f"{field} > USPS_R({float(s.maximum)!r})")
        elif s.kind == "vector":
            finite += [f"!usps_isfinite({field}[{i}])" for i in range(3)]
        elif s.kind == "int":  # an int setting has both bounds (spec.Setting)
            assert s.minimum is not None and s.maximum is not None, s.name
            ranges.append(f"{field} < {int(s.minimum)} || {field} > {int(s.maximum)}")
        elif s.kind == "choice":
            ranges.append(f"{field} < 0 || {field} > {len(s.choices) - 1}")
        elif s.kind == "bool":
            ranges.append(f"{field} < 0 || {field} > 1")
    return finite, ranges


def controller_outputs() -> dict[str, str]:
    from derive import codegen, controllers
    from usps import spec

    by_key, inner, ctx = c_api_context()
    kernels = [f for group in by_key.values() for f in group] + [inner]
    source = "derive/controllers.py, derive/equations.py"
    files = codegen.generate([inner], inner.name(), inner.name(), source, doc=controllers.attitude_doc(inner),
                             kernel=True)
    for (equation, saturation, _), (step, command, position) in by_key.items():
        family = spec.controller(equation).family
        files.update(codegen.generate([step], step.name(), step.name(), source, kernel=True,
                                      doc=controllers.kernel_doc(step, equation, saturation, True),
                                      composed_of=(command, inner, controllers.step_wiring(family))))
        files.update(codegen.generate([command], command.name(), command.name(), source, kernel=True,
                                      doc=controllers.kernel_doc(command, equation, saturation, False)))
        files.update(codegen.generate([position], position.name(), position.name(), source, kernel=True,
                                      doc=controllers.kernel_doc(position, equation, saturation, False, False)))
    # CasADi reports VM work sizes (sz_w), but its SX C code keeps every temporary in locals: size the
    # caller's work arrays by what the emitted code actually indexes, so firmware stacks stay small
    uses_work = any(re.search(r"\bw\[|\biw\[", files[f.name() + ".c"]) for f in kernels)
    ctx["sz_w"] = max(int(f.sz_w()) for f in kernels) if uses_work else 0
    ctx["sz_iw"] = max(int(f.sz_iw()) for f in kernels) if uses_work else 0
    ctx["kernel_headers"] = [f.name() + ".h" for f in kernels]
    ctx["flight_fields"] = flight_fields()
    ctx["flight_choices"] = flight_choices()
    ctx["flight_finite"], ctx["flight_ranges"] = flight_checks()
    for name in ("usps_types.h", "usps_layout.h", "usps_controller.h", "usps_controller.c", "usps_sim.h",
                 "usps_paper_config.h", "usps_actuators.h", "usps_estimators.h"):
        files[name] = render(name + ".j2", banner=provenance.c_banner(f"derive/templates/{name}.j2"), **ctx)
    return files


def runtime_outputs() -> dict[str, str]:
    """The hand-written runtime (csrc/runtime/), copied in so that generated/ alone builds the firmware."""
    return {p.name: provenance.c_banner(f"{p.relative_to(provenance.ROOT).as_posix()}, copied") + p.read_text()
            for p in provenance.runtime_files()}


def build_all() -> dict[str, str]:
    files = {}
    for step in (paper_outputs, precision_header, dynamics_outputs, controller_outputs, runtime_outputs):
        t0 = time.perf_counter()
        files.update(step())
        print(f"  {step.__name__}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive")
    ap.add_argument("--out", type=pathlib.Path, default=GENERATED, help="output folder (default generated/)")
    ap.add_argument("--stale", action="store_true", help="exit 1 if the output folder was made from other inputs")
    ap.add_argument("--requirements", action="store_true", help="print the pinned tools (pyproject's derive extra)")
    args = ap.parse_args(argv)
    if args.requirements:
        print(" ".join(f"{k}=={v}" for k, v in provenance.pins().items()))
        return 0
    if args.stale:
        current = provenance.input_hash()
        stale = [p.name for p in generated_files(args.out) if provenance.stamped_hash(p.read_text()) != current]
        if stale:
            print("stale (run `make derive`): " + ", ".join(stale))
            return 1
        print(f"{args.out} is up to date (input hash {current})")
        return 0
    provenance.check_pins()
    t0 = time.perf_counter()
    files = build_all()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in sorted(files.items()):
        (args.out / name).write_text(text)
    # the output folder holds exactly what this run generates: a kernel or file that is gone is deleted
    removed = [p.name for p in generated_files(args.out) if p.name not in files]
    for name in removed:
        (args.out / name).unlink()
    print(f"wrote {len(files)} files to {args.out} in {time.perf_counter() - t0:.1f} s"
          + (f", deleted {', '.join(removed)}" if removed else ""), file=sys.stderr)
    return 0


def generated_files(folder: pathlib.Path) -> list[pathlib.Path]:
    """The files of a generated/ folder: every one carries the input hash in its banner."""
    return sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in {".c", ".h", ".md", ".json"})


if __name__ == "__main__":
    sys.exit(main())
