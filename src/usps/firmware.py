"""Cortex-M4F builds of generated/ and the firmware example: objects, budgets, QEMU run.

`python -m usps.firmware --out out/firmware` builds everything with arm-none-eabi-gcc, checks the
objects (no heap, no I/O, no mutable static state), measures flash and stack of one controller step and
one simulator step, runs the Fig. 2(a) example under qemu-system-arm, counts the instructions of every
controller's step on a Cortex-M4F (single) and a Cortex-M7 (double) and writes report.md/report.json.
"""

import argparse
import json
import pathlib
import re
import subprocess
import sys
from collections.abc import Sequence
from typing import Any


def _checkout() -> pathlib.Path:
    """The source checkout (generated/ and csrc/ are not installed with the package): cwd or a parent."""
    for d in [pathlib.Path.cwd(), *pathlib.Path.cwd().parents]:
        if (d / "generated" / "usps_sim.c").exists() and (d / "csrc" / "firmware").is_dir():
            return d
    return pathlib.Path.cwd()


ROOT = _checkout()
GENERATED = ROOT / "generated"
FIRMWARE = ROOT / "csrc" / "firmware"
CC = "arm-none-eabi-gcc"
MCU = ["-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"]
STRICT = ["-O2", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wdouble-promotion", "-Wshadow", "-Wfloat-equal",
          "-Wundef", "-Wmissing-prototypes", "-Wcast-qual", "-Werror"]
SECTIONS = ["-ffunction-sections", "-fdata-sections"]
LINK = ["--specs=rdimon.specs", f"-T{FIRMWARE / 'link.ld'}", "-Wl,--gc-sections"]
LIBS = ["-lm", "-lc", "-lrdimon"]
QEMU = ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-semihosting", "-kernel"]
# instruction counts: under -icount shift=0 one instruction is 1 ns of virtual time and SysTick (25 MHz)
# ticks every 40 of them (csrc/firmware/cycles.c calibrates this with 100 000 nops)
COST_TARGETS = {
    "Cortex-M4F, single": (MCU, ["-DUSPS_SINGLE_PRECISION"], ["-M", "mps2-an386", "-cpu", "cortex-m4"]),
    "Cortex-M7, double": (["-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"], [],
                          ["-M", "mps2-an500", "-cpu", "cortex-m7"]),
}
# ceilings on the single-precision step (instructions, the full-checked usps_control_*): the cycle goal,
# (18) <= 2000 and (20) <= 2300, held as a regression test
COST_CEILING = {18: 2000, 20: 2300}
# the swing EKF (issue 26's goals, Cortex-M4F single, with the encoder): one IMU sample, and a whole flight tick of
# (18) (EKF, disturbance observer, step, allocation)
SWING_CEILING, FLIGHT_TICK_CEILING = 1500, 5000
# the same step at large angles (cycles.c: swing and roll/pitch 0.9 rad, heading 2 rad), where every sine and
# cosine takes the full reduction: its worst case; regression ceilings a little above what is measured now
LARGE_ANGLE_CEILING = {18: 2300, 20: 2450}
# bytes main.c paints below its frame to measure the stack (PAINT_WORDS words)
PAINTED = 8192 * 4
# budgets stated in docs/firmware.md (single precision, USPS_ONLY_CONTROLLER=18)
BUDGET = {"control_flash": 8 * 1024, "control_stack": 1024}
FORBIDDEN = re.compile(r"^(malloc|calloc|realloc|free|_malloc_r|_free_r|printf|puts|putchar|fopen|fwrite|fprintf|"
                       r"write|_write|sprintf|snprintf|exit|abort)$")

KERNEL = re.compile(r"^usps_ctrl_(payload|uav)_\d+(_tanh|_algebraic)?$")

CONTROL_ONLY = r"""
#include "usps_controller.h"
#include "usps_paper_config.h"
volatile usps_real sink;
int main(void) {
  usps_params p = {USPS_PAPER_M_Q, USPS_PAPER_M_P, USPS_PAPER_L, USPS_PAPER_G,
                   {USPS_PAPER_J0, USPS_PAPER_J1, USPS_PAPER_J2}};
  usps_gains k;
  usps_reference r;
  usps_control out;
  usps_real x[USPS_N_PAYLOAD_STATE];
  int i;
  unsigned char* b = (unsigned char*)&k;
  for (i = 0; i < (int)sizeof k; ++i) b[i] = 0;
  b = (unsigned char*)&r;
  for (i = 0; i < (int)sizeof r; ++i) b[i] = 0;
  for (i = 0; i < USPS_N_PAYLOAD_STATE; ++i) x[i] = sink;
  k.controller = USPS_CTRL_PD_18;
#if WITH_CALL
  sink = (usps_real)usps_control_payload(&p, &k, &r, x, 0, &out) + out.tau[0];
#else
  (void)out;
  sink = x[0] + p.m_q;
#endif
  return 0;
}
"""

SIM_ONLY = r"""
#include "usps_sim.h"
volatile usps_real sink;
int main(void) {
  usps_sim_config c;
  usps_real x[USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR];
  int i, n, s;
  unsigned char* b = (unsigned char*)&c;
  for (i = 0; i < (int)sizeof c; ++i) b[i] = 0;
  for (i = 0; i < USPS_N_PAYLOAD_STATE + USPS_N_CHIBAR; ++i) x[i] = sink;
  c.gains.controller = USPS_CTRL_PD_18;
#if WITH_CALL
  sink = (usps_real)usps_sim_run(&c, x, USPS_R(0.005), 1, 1, 0, 0, &n, &s);
#else
  (void)n; (void)s;
  sink = x[0] + c.d[0];
#endif
  return 0;
}
"""


def run(cmd: Sequence[object], **kw: Any) -> str:
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))}\n{r.stdout}{r.stderr}")
    return r.stdout


def precision_flags(single: bool) -> list[str]:
    return ["-DUSPS_SINGLE_PRECISION"] if single else []


def compile_objects(out: pathlib.Path, single: bool) -> list[pathlib.Path]:
    """Every generated .c, strict, with stack usage; returns the object paths."""
    out.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in sorted(GENERATED.glob("*.c")):
        obj = out / (src.stem + ".o")
        run([CC, *MCU, *STRICT, *SECTIONS, "-fstack-usage", *precision_flags(single), f"-I{GENERATED}", "-c", src,
             "-o", obj])
        objs.append(obj)
    return objs


# Cortex-M4F has a single-precision FPU only: double arithmetic becomes __aeabi_d* calls, and the
# double libm functions would be linked
DOUBLE = re.compile(r"^(__aeabi_d\w+|__aeabi_f2d|__aeabi_i2d|__aeabi_l2d|sin|cos|tan|asin|acos|atan|atan2|sqrt|pow|"
                    r"exp|log|tanh|fabs|fmax|fmin)$")


def check_objects(objs: list[pathlib.Path], single: bool = False) -> list[str]:
    """No heap, no I/O, no mutable static state (and in single precision no double arithmetic): nm."""
    problems = []
    for obj in objs:
        for line in run(["arm-none-eabi-nm", obj]).splitlines():
            parts = line.split()
            kind, name = (parts[0], parts[1]) if len(parts) == 2 else (parts[1], parts[2])
            if kind == "U" and FORBIDDEN.match(name):
                problems.append(f"{obj.name}: references {name}")
            if single and kind == "U" and DOUBLE.match(name):
                problems.append(f"{obj.name}: double arithmetic in single precision ({name})")
            if kind in "DdBbCGgSs":
                problems.append(f"{obj.name}: mutable static object {name} ({kind})")
    return problems


def stack_usage(objdir: pathlib.Path) -> dict[str, tuple[int, str]]:
    """Per-function static stack (bytes) from -fstack-usage."""
    out = {}
    for su in objdir.glob("*.su"):
        for line in su.read_text().splitlines():
            loc, size, kind = line.rsplit("\t", 2)
            out[loc.rsplit(":", 1)[-1]] = (int(size), kind)
    return out


# the swing EKF's call chains (entry point, its runtime helpers, its generated kernel): their static frames add up
SWING_CHAINS: dict[str, tuple[str | tuple[str, ...], ...]] = {
    "usps_swing_ekf_predict": ("usps_swing_ekf_predict", "usps_params_check",
                               ("usps_swing_predict", "usps_swing_predict_correlated")),
    "usps_swing_ekf_encoder": ("usps_swing_ekf_encoder", "swing_ekf_accept", "usps_swing_update_encoder"),
    "usps_swing_ekf_accel": ("usps_swing_ekf_accel", "tension_update", "swing_ekf_accept", "usps_params_check",
                             "usps_swing_update_accel"),
    "usps_swing_ekf_tension": ("usps_swing_ekf_tension", "tension_update", "swing_ekf_accept", "usps_params_check",
                               "usps_swing_update_tension"),
}


def swing_stack(su: dict[str, tuple[int, str]]) -> dict[str, int]:
    """Stack of each swing-EKF entry point: the sum of its chain's static frames (-fstack-usage; a helper the
    compiler inlined has no frame of its own and adds nothing; of alternatives, the larger), an upper bound of the
    deepest path."""
    def frame(f: str | tuple[str, ...]) -> int:
        return max(frame(g) for g in f) if isinstance(f, tuple) else su[f][0] if f in su else 0

    return {entry: sum(frame(f) for f in chain) for entry, chain in SWING_CHAINS.items()}


def text_size(elf: pathlib.Path) -> int:
    return int(run(["arm-none-eabi-size", "-A", elf]).split(".text")[1].split()[0])


def link_probe(out: pathlib.Path, name: str, program: str, single: bool, with_call: bool,
               defines: tuple[str, ...] = ()) -> pathlib.Path:
    src = out / f"{name}.c"
    src.write_text(program)
    elf = out / f"{name}_{int(with_call)}.elf"
    sources = [FIRMWARE / "startup.S", src] + sorted(GENERATED.glob("*.c"))
    run([CC, *MCU, *STRICT, *SECTIONS, *precision_flags(single), "-DUSPS_ONLY_CONTROLLER=18", *defines,
         f"-DWITH_CALL={int(with_call)}", f"-I{GENERATED}", *sources, *LINK, *LIBS, "-o", elf])
    return elf


def own_symbols(objs: list[pathlib.Path]) -> set[str]:
    names = set()
    for obj in objs:
        for line in run(["arm-none-eabi-nm", "--defined-only", obj]).splitlines():
            names.add(line.split()[-1])
    return names


def flash_of(out: pathlib.Path, name: str, program: str, single: bool, own: set[str],
             defines: tuple[str, ...] = ()) -> tuple[int, int]:
    """(flash of our code, flash incl. libm) that one call pulls in.

    Our code: sizes of the linked symbols defined in generated/ objects; with libm: .text of a program
    with the call minus the same program without it.
    """
    elf = link_probe(out, name, program, single, True, defines)
    with_call = text_size(elf)
    without = text_size(link_probe(out, name, program, single, False, defines))
    ours = 0
    for line in run(["arm-none-eabi-nm", "-S", "-t", "d", "--defined-only", elf]).splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "TtRr" and parts[3] in own:
            ours += int(parts[1])
    return ours, with_call - without


def build_example(out: pathlib.Path, single: bool) -> pathlib.Path:
    elf = out / "fig2a_pd.elf"
    sources = [FIRMWARE / "startup.S", FIRMWARE / "main.c"] + sorted(GENERATED.glob("*.c"))
    run([CC, *MCU, *STRICT, *SECTIONS, *precision_flags(single), "-DUSPS_ONLY_CONTROLLER=18", f"-I{GENERATED}",
         f"-I{ROOT / 'csrc'}", *sources, *LINK, *LIBS, "-o", elf])
    return elf


def _found(pattern: str, text: str) -> re.Match[str]:
    """The first match of a line the firmware must print, or an error that shows what it printed."""
    m = re.search(pattern, text, re.M)
    if m is None:
        raise RuntimeError(f"the firmware's output has no line matching {pattern!r}:\n{text[-2000:]}")
    return m


def run_example(elf: pathlib.Path, timeout: float = 300) -> dict[str, Any]:
    text = run([*QEMU, elf], timeout=timeout)
    x = {int(m.group(1)): int(m.group(2)) * 1e-6 for m in re.finditer(r"^x\[(\d+)\] (-?\d+)$", text, re.M)}
    stack = _found(r"stack: control step (\d+) bytes, simulator step (\d+) bytes", text)
    loops = _found(r"stack: position loop (\d+) bytes, attitude loop (\d+) bytes", text)
    status = _found(r"run: status (\d+)", text)
    deepest = max(int(v) for v in (*stack.groups(), *loops.groups()))
    if deepest >= PAINTED - 64:
        raise RuntimeError(f"a stack measure ({deepest} B) reached the painted area's end ({PAINTED} B): clipped")
    return {"output": text, "x": [x[i] for i in sorted(x)], "status": int(status.group(1)),
            "stack_control": int(stack.group(1)), "stack_sim": int(stack.group(2)),
            "stack_position": int(loops.group(1)), "stack_attitude": int(loops.group(2))}


def instruction_costs(out: pathlib.Path) -> dict[str, Any]:
    """{target: {"calibration": n, "costs": [{what, equation, saturation, instructions}]}} from cycles.c."""
    result: dict[str, Any] = {}
    out.mkdir(parents=True, exist_ok=True)
    for name, (mcu, defines, machine) in COST_TARGETS.items():
        elf = out / f"cycles_{len(result)}.elf"
        run([CC, *mcu, *STRICT, *SECTIONS, *defines, f"-I{GENERATED}", FIRMWARE / "startup.S", FIRMWARE / "cycles.c",
             *sorted(GENERATED.glob("*.c")), *LINK, *LIBS, "-o", elf])
        text = run(["qemu-system-arm", *machine, "-icount", "shift=0", "-nographic", "-semihosting", "-kernel", elf],
                   timeout=300)
        costs = [{"what": m.group(1), "equation": int(m.group(2)),
                  "saturation": ("tanh", "algebraic")[int(m.group(3))], "instructions": int(m.group(4))}
                 for m in re.finditer(r"^cost (\w+) (\d+) (\d+) (\d+)$", text, re.M)]
        calibration = int(_found(r"^calibration (\d+)", text).group(1))
        errors = re.findall(r"^status (-?\d+) for controller (\d+)$", text, re.M)
        result[name] = {"calibration": calibration, "costs": costs, "errors": errors}
    return result


def build_all(out: pathlib.Path) -> dict[str, Any]:
    report = {"instructions": instruction_costs(out)}
    for precision, single in (("double", False), ("single", True)):
        d = out / precision
        objs = compile_objects(d / "obj", single)
        su = stack_usage(d / "obj")
        elf = build_example(d, single)
        ex = run_example(elf)
        own = own_symbols(objs)
        # the paper's step, and the same with [limits] (each build links its kernels only)
        control_own, control_total = flash_of(d, "control_only", CONTROL_ONLY, single, own, ("-DUSPS_WITHOUT_LIMITS",))
        limited_own, _ = flash_of(d, "control_limited", CONTROL_ONLY, single, own, ("-DUSPS_ONLY_LIMITED",))
        sim_own, sim_total = flash_of(d, "sim_only", SIM_ONLY, single, own)
        report[precision] = {
            "object_problems": check_objects(objs, single),
            "control_flash": control_own, "control_flash_with_libm": control_total, "limited_flash": limited_own,
            "sim_flash": sim_own, "sim_flash_with_libm": sim_total,
            "stack_static": {f: su[f][0] for f in ("usps_control_payload", "control_eval", "usps_sim_run", "integrate",
                                                    "usps_sim_derivative") if f in su},
            "kernel_stack_max": max(v[0] for k, v in su.items() if KERNEL.match(k)),
            "swing_stack": swing_stack(su),
            "example": {k: v for k, v in ex.items() if k != "output"},
            "example_output": ex["output"],
        }
    return report


def write_report(report: dict[str, Any], out: pathlib.Path) -> None:
    s = report["single"]
    lines = ["# Cortex-M4F build report (arm-none-eabi-gcc, -O2, USPS_ONLY_CONTROLLER=18)\n",
             "| | double | single | budget (single) |", "|---|---|---|---|"]
    for key, label, budget in (("control_flash", "flash of one controller step (B, generated code)", "control_flash"),
                               ("control_flash_with_libm", "... with the libm it pulls in (B)", None),
                               ("limited_flash", "flash of one controller step with [limits] (B, generated code)",
                                "control_flash"),
                               ("sim_flash", "flash of one simulator step (B, generated code)", None),
                               ("sim_flash_with_libm", "... with the libm it pulls in (B)", None)):
        lines.append(f"| {label} | {report['double'][key]} | {s[key]} | {BUDGET.get(budget, '') if budget else ''} |")
    lines.append(f"| stack of one controller step (B, measured by stack painting on QEMU) | "
                 f"{report['double']['example']['stack_control']} | {s['example']['stack_control']} | "
                 f"{BUDGET['control_stack']} |")
    for key, label in (("stack_position", "stack of the position loop alone (B, measured)"),
                       ("stack_attitude", "stack of the attitude loop alone (B, measured)")):
        lines.append(f"| {label} | {report['double']['example'][key]} | {s['example'][key]} | "
                     f"{BUDGET['control_stack']} |")
    lines.append(f"| stack of one simulator step (B, measured) | {report['double']['example']['stack_sim']} | "
                 f"{s['example']['stack_sim']} | |")
    lines.append(f"| largest kernel frame (B, -fstack-usage) | {report['double']['kernel_stack_max']} | "
                 f"{s['kernel_stack_max']} | |")
    lines.append("| stack of the swing EKF's deepest entry point (B, sum of -fstack-usage frames) | "
                 f"{max(report['double']['swing_stack'].values())} | {max(s['swing_stack'].values())} | "
                 f"{BUDGET['control_stack']} |")
    lines.append("\nStatic frames (-fstack-usage, single): " +
                 ", ".join(f"{k} {v} B" for k, v in s["stack_static"].items()))
    lines.append("\nObject checks (no heap, no I/O, no mutable static state): " +
                 ("clean" if not (s["object_problems"] or report["double"]["object_problems"]) else
                  "; ".join(s["object_problems"] + report["double"]["object_problems"])))
    lines += ["", "## Instructions per call (QEMU -icount shift=0, SysTick-timed, calibration "
              + ", ".join(f"{v['calibration']} for 100000 nops" for v in report["instructions"].values()) + ")", "",
              "| entry point | controller | " + " | ".join(report["instructions"]) + " |",
              "|---|---|" + "---|" * len(report["instructions"])]
    targets = list(report["instructions"].values())
    for row, cost in enumerate(targets[0]["costs"]):
        label = f"({cost['equation']}) {cost['saturation']}" if cost["equation"] else "quad-X"
        counts = " | ".join(str(t["costs"][row]["instructions"]) for t in targets)
        lines.append(f"| {cost['what']} | {label} | {counts} |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m usps.firmware")
    ap.add_argument("--out", type=pathlib.Path, default=ROOT / "out" / "firmware")
    a = ap.parse_args(argv)
    if not (FIRMWARE / "main.c").exists():
        print("usps.firmware: needs the repository (its csrc/ and generated/): run it from a checkout of usps; "
              "an installed package exports its C with `usps export-c DIR`", file=sys.stderr)
        return 2
    report = build_all(a.out)
    write_report(report, a.out)
    print((a.out / "report.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
