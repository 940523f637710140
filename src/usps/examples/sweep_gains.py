"""A gain map on your machine: `python -m usps.examples.sweep_gains [OUT]`.

Settling time of Fig. 2(a) with (18) over a 5 x 5 grid of (k_c1, k_c2), three random initial swings per point,
through `usps.analysis.sweep` (the same as `usps sweep --vary kc1=grid:1:3:5 --vary kc2=grid:2:6:5 --vary
initial.g1=uniform:-0.15:0.15 --n 3`). Run it again with the same OUT: it resumes and does no work.
"""

import pathlib
import sys
import tempfile

import numpy as np

from usps.analysis import sweep


def gain_map(out: str | pathlib.Path, duration: float = 20.0) -> tuple[dict, dict]:
    """The summary, and the mean settling time per (k_c1, k_c2) of the converged runs."""
    summary = sweep.run("fig2a", ["kc1=grid:1:3:5", "kc2=grid:2:6:5", "initial.g1=uniform:-0.15:0.15"], n=3,
                        out=out, duration=duration, controller="pd")
    t = sweep.read(out)
    assert t is not None, "the sweep wrote no runs"
    kc1, kc2 = np.asarray(t.column("kc1")), np.asarray(t.column("kc2"))
    conv, ts = np.asarray(t.column("converged")), np.asarray(t.column("settling_time"))
    table = {(a, b): float(ts[(kc1 == a) & (kc2 == b) & conv].mean()) if ((kc1 == a) & (kc2 == b) & conv).any()
             else None for a, b in zip(kc1, kc2)}
    return summary, table


if __name__ == "__main__":
    out = sys.argv[1] if len(sys.argv) > 1 else tempfile.mkdtemp()
    summary, table = gain_map(out)
    print(f"{summary['runs']} runs, {summary['converged']} converged; results in {out}")
    for (a, b), ts in sorted(table.items()):
        print(f"k_c1 = {a:.1f}, k_c2 = {b:.1f}: " + (f"settles in {ts:.1f} s" if ts is not None else "not converged"))
