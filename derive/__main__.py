"""`python -m derive [--out DIR]`: the whole pipeline behind `make derive`.

1. derive the model and judge the paper (generated/paper_check.json, PAPER_CHECK.md);
2. emit the CasADi dynamics (generated/usps_dynamics.{c,h}) and the precision header.

`--stale` only compares the input hash stamped in generated/ with the current one.
"""

import argparse
import json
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
        M=sp.latex(M), C=sp.latex(model.coriolis_matrix()), G=sp.latex(model.gravity_vector()),
        S=sp.latex(model.schur_complement()), detM=sp.latex(sp.factor(sp.trigsimp(M.det(method="berkowitz")))),
        W=sp.latex(model.body_rate_matrix()), Pi=sp.latex(model.euler_rate_matrix()), A=sp.latex(A), B=sp.latex(B),
    )
    return {"paper_check.json": json.dumps(public, indent=1, ensure_ascii=False) + "\n", "PAPER_CHECK.md": md}


def dynamics_outputs():
    from derive import codegen, dynamics

    return codegen.generate(dynamics.functions(), "usps_dynamics", "usps_dyn_", "derive/dynamics.py, derive/model.py")


def precision_header():
    from derive import codegen

    return {"usps_real.h": render("usps_real.h.j2", banner=provenance.c_banner("derive/templates/usps_real.h.j2"),
                                  math=codegen._MATH)}


def build_all():
    files = {}
    for step in (paper_outputs, precision_header, dynamics_outputs):
        t0 = time.perf_counter()
        files.update(step())
        print(f"  {step.__name__}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m derive")
    ap.add_argument("--out", type=pathlib.Path, default=GENERATED, help="output folder (default generated/)")
    ap.add_argument("--stale", action="store_true", help="exit 1 if generated/ was made from other inputs")
    args = ap.parse_args(argv)
    if args.stale:
        current = provenance.input_hash()
        stale = [p.name for p in sorted(GENERATED.glob("usps_*")) if provenance.stamped_hash(p.read_text()) != current]
        if stale:
            print("stale (run `make derive`): " + ", ".join(stale))
            return 1
        print(f"generated/ is up to date (input hash {current})")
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
