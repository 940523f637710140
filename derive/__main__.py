"""`python -m derive [--out DIR]`: the whole pipeline behind `make derive`.

1. derive the model and judge the paper (generated/paper_check.json, PAPER_CHECK.md);
2. emit the CasADi dynamics (generated/usps_dynamics.{c,h}) and the precision header;
3. emit the controller kernels (CasADi) and the controller and simulator API (Jinja templates).

`--stale` only compares the input hash stamped in generated/ with the current one.
"""

import argparse
import json
import re
import pathlib
import sys
import time

from derive import provenance

GENERATED = provenance.ROOT / "generated"


def render(template, **context):
    import jinja2

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(provenance.DERIVE / "templates"),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True)
    return env.get_template(template).render(**context)


def paper_outputs():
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
    return {"paper_check.json": json.dumps(public, indent=1, ensure_ascii=False) + "\n", "PAPER_CHECK.md": md}


def dynamics_outputs():
    from derive import codegen, dynamics

    return codegen.generate(dynamics.functions(), "usps_dynamics", "usps_dyn_", "derive/dynamics.py, derive/model.py")


def precision_header():
    from derive import codegen

    return {"usps_real.h": render("usps_real.h.j2", banner=provenance.c_banner("derive/templates/usps_real.h.j2"),
                                  math=codegen._MATH)}


CONTROLLER_ENUMS = {18: "PD_18", 19: "SAT_PD_19", 20: "NESTED_SAT_20", 21: "NESTED_SAT2_21",
                    28: "UAV_PD_28", 29: "UAV_SAT_PD_29", 30: "UAV_NESTED_SAT_30", 31: "UAV_PID_31"}


def c_api_context():
    """What the C templates need, all of it read from layout.py and the kernels themselves."""
    from derive import controllers, layout

    by_key = controllers.kernels()
    kernels = list(by_key.values())
    by_equation = {}
    for (equation, saturation), f in by_key.items():
        by_equation.setdefault(equation, []).append((saturation, f.name()))
    table = []
    for family, ctrls in (("payload", layout.PAYLOAD_CONTROLLERS), ("uav", layout.UAV_CONTROLLERS)):
        for name, eq in ctrls.items():
            table.append({"enum": "USPS_CTRL_" + CONTROLLER_ENUMS[eq], "equation": eq, "payload": family == "payload",
                          "doc": f"({eq}) {name}", "kernels": by_equation[eq]})
    k0 = kernels[0]
    control_out = [(k0.name_out(i), k0.size1_out(i)) for i in range(k0.n_out())]
    log_fields = [(name, s.start, s.stop - s.start) for name, s in layout.log_slices().items()]
    return kernels, dict(
        payload_state=layout.PAYLOAD_STATE, uav_state=layout.UAV_STATE, n_payload=layout.N_PAYLOAD_STATE,
        n_uav=layout.N_UAV_STATE, n_chibar=layout.N_CHIBAR, n_log=layout.N_LOG, n_reference=layout.N_REFERENCE,
        n_gains=layout.N_GAINS, statuses=layout.STATUS, controllers=table, saturations=layout.SATURATIONS,
        gain_vectors=layout.GAIN_VECTORS, gain_scalars=layout.GAIN_SCALARS, reference=layout.REFERENCE,
        reference_yaw=layout.REFERENCE_YAW, control_out=control_out, log_fields=log_fields,
        swing_limit=layout.SWING_LIMIT, pitch_limit=layout.PITCH_LIMIT,
    )


def controller_outputs():
    from derive import codegen

    kernels, ctx = c_api_context()
    files = codegen.generate(kernels, "usps_control_kernels", "usps_ck_", "derive/controllers.py")
    # CasADi reports VM work sizes (sz_w), but its SX C code keeps every temporary in locals: size the
    # caller's work arrays by what the emitted code actually indexes, so firmware stacks stay small
    uses_work = re.search(r"\bw\[|\biw\[", files["usps_control_kernels.c"]) is not None
    ctx["sz_w"] = max(int(f.sz_w()) for f in kernels) if uses_work else 0
    ctx["sz_iw"] = max(int(f.sz_iw()) for f in kernels) if uses_work else 0
    for name in ("usps_types.h", "usps_controller.h", "usps_controller.c", "usps_sim.h", "usps_sim.c"):
        files[name] = render(name + ".j2", banner=provenance.c_banner(f"derive/templates/{name}.j2"), **ctx)
    return files


def build_all():
    files = {}
    for step in (paper_outputs, precision_header, dynamics_outputs, controller_outputs):
        t0 = time.perf_counter()
        files.update(step())
        print(f"  {step.__name__}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m derive")
    ap.add_argument("--out", type=pathlib.Path, default=GENERATED, help="output folder (default generated/)")
    ap.add_argument("--stale", action="store_true", help="exit 1 if the output folder was made from other inputs")
    args = ap.parse_args(argv)
    if args.stale:
        current = provenance.input_hash()
        stale = [p.name for p in sorted(args.out.glob("usps_*")) if provenance.stamped_hash(p.read_text()) != current]
        if stale:
            print("stale (run `make derive`): " + ", ".join(stale))
            return 1
        print(f"{args.out} is up to date (input hash {current})")
        return 0
    t0 = time.perf_counter()
    files = build_all()
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in sorted(files.items()):
        (args.out / name).write_text(text)
    print(f"wrote {len(files)} files to {args.out} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
