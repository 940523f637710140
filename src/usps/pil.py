"""Processor-in-the-loop (`make pil`): the generated flight controller built for a Cortex-M4F in single precision
runs under qemu-system-arm (mps2-an386, -icount shift=0) and closes the loop with the host simulator at the
control rate over semihosting stdin/stdout (csrc/firmware/pil.c: each tick the measured state in, the command
out, every number as the hex of its bits). The same run on the host (usps._cusps_single, the controller in the
simulator) is the comparison; the firmware counts each tick's instructions inside QEMU (SysTick under
-icount shift=0 ticks every 40 instructions).

    python -m usps.pil [--scenario fig2a] [--controller pd] [--duration 10] [--rate 200] [--dt 0.001]

prints its last line as ``pil: N ticks, max |q - q_host| X m, worst tick W instructions``.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import struct
import subprocess
import sys
import tempfile
from typing import Any

import numpy as np

from usps import firmware, spec
from usps.validate import UspsError

PIL_SOURCE = firmware.FIRMWARE / "pil.c"
QEMU = ["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none", "-serial",
        "none", "-semihosting-config", "enable=on,target=native", "-icount", "shift=0", "-kernel"]
CHUNK = 512  # config bytes per request line


def build(out: pathlib.Path) -> pathlib.Path:
    """The PIL firmware: pil.c with every generated source, single precision, for the Cortex-M4F."""
    out.mkdir(parents=True, exist_ok=True)
    elf = out / "pil.elf"
    sources = [firmware.FIRMWARE / "startup.S", PIL_SOURCE] + sorted(firmware.GENERATED.glob("*.c"))
    firmware.run([firmware.CC, *firmware.MCU, *firmware.STRICT, *firmware.SECTIONS, "-DUSPS_SINGLE_PRECISION",
                  f"-I{firmware.GENERATED}", *sources, *firmware.LINK, *firmware.LIBS, "-o", elf])
    return elf


def _hex(v: float) -> str:
    return f"{struct.unpack('<I', struct.pack('<f', v))[0]:x}"


def _real(word: str) -> float:
    return float(struct.unpack("<f", struct.pack("<I", int(word, 16)))[0])


class Target:
    """One QEMU process running the PIL firmware."""

    def __init__(self, elf: pathlib.Path):
        self.proc = subprocess.Popen([*QEMU, str(elf)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                     bufsize=1)
        self.hello = self._read().split()

    def _read(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the PIL firmware stopped (QEMU exit status {self.proc.poll()})")
        return line

    def ask(self, request: str) -> list[str]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(request + "\n")
        self.proc.stdin.flush()
        return self._read().split()

    def close(self) -> None:
        if self.proc.poll() is None:
            assert self.proc.stdin is not None
            self.proc.stdin.write("Q\n")
            self.proc.stdin.flush()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()


def _send_config(target: Target, ffi: Any, s: Any) -> None:
    """The host's usps_sim_config in the firmware's layout: the parts without pointers byte for byte (their
    layouts agree, which the firmware's offsets confirm), the waypoint table apart."""
    hello = target.hello
    if len(hello) != 9 or hello[0] != "pil" or hello[7:] != ["4", f"{spec.N_PAYLOAD_STATE:x}"]:
        raise RuntimeError(f"not the PIL firmware of this build: {hello}")
    fw_traj, fw_wp, fw_d, fw_flight, fw_ext, fw_wp_size = (int(h, 16) for h in hello[1:7])
    off = {name: ffi.offsetof("usps_sim_config", name) for name in ("traj", "d", "flight", "external")}
    wp = ffi.offsetof("usps_trajectory", "waypoints")
    gains_end = ffi.offsetof("usps_sim_config", "gains") + ffi.sizeof("usps_gains")
    # the reference's numbers end where the firmware's pointer starts, and the reference starts where the gains
    # end on the target (4-byte alignment there); the host may pad before its wider pointer and before the
    # reference that holds it
    pointer = ffi.sizeof("void*")
    top = ffi.offsetof("usps_sim_config", "stop_on_slack") + ffi.sizeof("int")  # d to stop_on_slack: 4-byte fields
    if (gains_end, fw_wp_size) != (fw_traj, ffi.sizeof("usps_waypoints")) or \
            not 0 <= wp - fw_wp < pointer or not 0 <= off["traj"] - gains_end < pointer or \
            not 0 <= (fw_flight - fw_d) - (top - off["d"]) < 8 or off["external"] - off["flight"] != fw_ext - fw_flight:
        raise RuntimeError(f"the firmware's usps_sim_config differs from the host's beyond its pointers: {hello}")
    raw = bytes(ffi.buffer(s, off["external"]))
    # params and gains; the reference before its pointer; d to the limits; the flight table
    for start, end, to in ((0, gains_end, 0), (off["traj"], off["traj"] + fw_wp, fw_traj),
                           (off["d"], top, fw_d), (off["flight"], off["external"], fw_flight)):
        for k in range(start, end, CHUNK):
            target.ask(f"G {to + k - start:x} {raw[k:min(k + CHUNK, end)].hex()}")
    table = s.traj.waypoints
    if table != ffi.NULL:
        blob = bytes(ffi.buffer(table, ffi.sizeof("usps_waypoints")))
        for k in range(0, len(blob), CHUNK):
            target.ask(f"W {k:x} {blob[k:k + CHUNK].hex()}")
    if target.ask(f"R {int(table != ffi.NULL)}") != ["r", "0"]:
        raise RuntimeError("the firmware refused the configuration")


def fly(scenario: str = "fig2a", controller: str = "pd", duration: float = 10.0, rate: float = 200.0,
        dt: float = 0.001, out: pathlib.Path | None = None) -> dict[str, Any]:
    """Fly one scenario with the controller on the emulated target and on the host; returns the ticks (one at
    t = 0 and one at every control period up to and including t = duration), the largest UAV position difference
    (m), the worst tick's instructions (the flight controller's step and its applied-thrust update, as counted
    on the target) and both state logs (one sample per tick)."""
    from usps.core import bindings
    from usps.settings import scenarios
    from usps.settings.flight import Loop

    sc = scenarios.load(scenario)
    cfg = sc.config(controller)
    cfg = dataclasses.replace(cfg, loop=dataclasses.replace(cfg.loop, control_rate_hz=rate) if cfg.loop else
                              Loop(rate))
    x0 = sc.initial_state(cfg)
    steps_per_tick = round(1.0 / (rate * dt))
    if abs(steps_per_tick * rate * dt - 1.0) > 1e-9:
        raise UspsError("dt", f"must divide the control period 1/{rate:g} s, got {dt!r}")
    n_steps = round(duration / dt)
    L = bindings.lib("single")
    ffi = L.ffi
    with tempfile.TemporaryDirectory() as tmp:
        elf = build(out or pathlib.Path(tmp))
        target = Target(elf)
        try:
            _send_config(target, ffi, L.sim_config(cfg))
            n_plant = len(cfg.state_names) - (0 if cfg.gains.has_payload else spec.N_CHIBAR)
            worst, ticks, this_tick = [0], [0], [0]  # instructions of the worst tick, ticks, this tick's so far
            n_out = ffi.sizeof("usps_control") // ffi.sizeof("usps_real")

            @ffi.callback("int(void*, usps_real, usps_real, const usps_real*, const usps_real*, usps_control*)")
            def step(ctx: Any, t: float, h: float, x: Any, chibar: Any, ctl: Any) -> int:
                words = [_hex(t), _hex(h)] + [_hex(x[i]) for i in range(n_plant)] + \
                    [_hex(chibar[i]) for i in range(spec.N_CHIBAR)]
                reply = target.ask("S " + " ".join(words))
                status = int(reply[1], 16)
                if status == 0:
                    fields = ffi.cast("usps_real*", ctl)
                    for i, w in enumerate(reply[3:3 + n_out]):
                        fields[i] = _real(w)
                ticks[0] += 1
                this_tick[0] = int(reply[2], 16)
                return status

            @ffi.callback("int(void*, const usps_real*, usps_real)")
            def applied(ctx: Any, x: Any, F: float) -> int:
                reply = target.ask(f"A {_hex(F)}")
                worst[0] = max(worst[0], this_tick[0] + int(reply[2], 16))
                return int(reply[1], 16)

            status, _, x_pil, _ = L.run(cfg, x0, dt, n_steps, steps_per_tick, external=(step, applied))
        finally:
            target.close()
    status_host, _, x_host, _ = L.run(cfg, x0, dt, n_steps, steps_per_tick)
    if status != 0 or status_host != 0:
        raise RuntimeError(f"the runs did not finish: PIL status {status}, host status {status_host}")
    return {"ticks": ticks[0], "max_dq": float(np.abs(x_pil[:, :3] - x_host[:, :3]).max()),
            "worst_tick": worst[0], "x": x_pil, "x_host": x_host}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m usps.pil")
    ap.add_argument("--scenario", default="fig2a")
    ap.add_argument("--controller", default="pd")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--dt", type=float, default=0.001)
    a = ap.parse_args(argv)
    if not PIL_SOURCE.exists():
        print("usps.pil: needs the repository (its csrc/ and generated/): run it from a checkout of usps",
              file=sys.stderr)
        return 2
    try:
        r = fly(a.scenario, a.controller, a.duration, a.rate, a.dt)
    except UspsError as e:
        print(f"usps.pil: {e}", file=sys.stderr)
        return 2
    print(f"pil: {r['ticks']} ticks, max |q - q_host| {r['max_dq']:.3g} m, worst tick {r['worst_tick']} instructions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
