"""Figures of the paper and diagnostics (matplotlib, non-interactive backend)."""

from __future__ import annotations

from typing import Any

import numpy as np

from usps import convert, files, spec
from usps.core import bindings
from usps.files import PathLike, Progress
from usps.settings.config import Trajectory
from usps.settings.trajectory import Waypoints
from usps.sim.run import Result
from usps.validate import UspsError


def _save(fig: Any, path: PathLike) -> None:
    """savefig to a temporary name, then rename: an interrupted report leaves no truncated PNG."""
    with files.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)


def _finish(plt: Any, fig: Any, path: PathLike) -> None:
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend_outside(ax: Any, **kw: Any) -> None:
    """The legend beside the axes, never over the data."""
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **kw)


# one line style per controller of a figure: curves that coincide stay distinguishable (solid under dashed)
STYLES = ("-", "--", ":", "-.")


def label(res: Result) -> str:
    """A run's legend: its equation number and name, "(18) PD"."""
    return spec.controller(res.config.gains.equation).label


def fig2(runs: dict[Any, Result], path: PathLike) -> None:
    """Positions and swing angles vs time; runs: {(case, controller): Result}."""
    plt = _plt()
    cases = sorted({c for c, _ in runs})
    fig, axes = plt.subplots(len(cases), 2, figsize=(15, 4 * len(cases)), squeeze=False)
    for row, case in enumerate(cases):
        ctrls = [k for c, k in runs if c == case]
        for j, ctrl in enumerate(ctrls):
            r = runs[(case, ctrl)]
            for i, axis in enumerate("xyz"):
                axes[row, 0].plot(r.t, r.position[:, i], STYLES[j % 4], color=f"C{i}", label=f"q_{axis} {label(r)}")
            for i in range(2):
                axes[row, 1].plot(r.t, np.degrees(r.x[:, 3 + i]), STYLES[j % 4], color=f"C{i + 3}",
                                  label=f"gamma_{i + 1} {label(r)}")
        r = runs[(case, ctrls[0])]
        for i in range(3):
            axes[row, 0].axhline(r.qd[-1, i], color="grey", lw=0.5)
        axes[row, 0].set(title=f"{case}: UAV position", xlabel="t [s]", ylabel="m")
        axes[row, 1].set(title=f"{case}: swing angles", xlabel="t [s]", ylabel="deg")
        for ax in axes[row]:
            _legend_outside(ax, fontsize=8)
            ax.grid(alpha=0.3)
    _finish(plt, fig, path)


def error_norms(runs: dict[Any, Result], path: PathLike, title: str) -> None:
    """|q − q_d| of each run on a log scale; runs: {name: Result}."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4.5))
    for k, (name, r) in enumerate(runs.items()):
        e = np.linalg.norm(r.position - r.qd, axis=1)
        ax.semilogy(r.t, np.maximum(e, 1e-12), STYLES[k % 4], lw=1.2, label=f"{name}: {label(r)}")
    ax.set(xlabel="t [s]", ylabel="|q - q_d| [m]", title=title)
    ax.grid(alpha=0.3, which="both")
    _legend_outside(ax, fontsize=8)
    _finish(plt, fig, path)


def fig3(runs: dict[Any, Result], path: PathLike) -> None:
    """3D trajectories against the reference; runs: {(case, controller): Result}."""
    plt = _plt()
    cases = sorted({c for c, _ in runs})
    fig = plt.figure(figsize=(6 * len(cases), 5.5))
    for k, case in enumerate(cases):
        ax = fig.add_subplot(1, len(cases), k + 1, projection="3d")
        ctrls = [c for cc, c in runs if cc == case]
        qd = runs[(case, ctrls[0])].qd
        ax.plot(*qd.T, color="k", lw=2.5, alpha=0.25, label="reference q_d")
        for j, ctrl in enumerate(ctrls):
            r = runs[(case, ctrl)]
            ax.plot(*r.position.T, STYLES[j % 4], lw=1.2, label=f"{label(r)} (UAV path q)")
        plane = "\nq_d moves in the vertical plane x = y" if np.allclose(qd[:, 0], qd[:, 1]) else ""
        ax.set(title=f"{case}: UAV path q against the reference q_d{plane}", xlabel="x [m]", ylabel="y [m]",
               zlabel="z [m]")
        ax.legend(fontsize=9, loc="upper left", bbox_to_anchor=(0.0, 0.0))
    _finish(plt, fig, path)


def fig4(runs: dict[Any, Result], path: PathLike) -> None:
    """As the paper's Fig. 4: position errors and swing angles of each run; runs: {label: Result}."""
    plt = _plt()
    fig, axes = plt.subplots(len(runs), 2, figsize=(14, 3.6 * len(runs)), squeeze=False)
    for row, (name, r) in enumerate(runs.items()):
        e = r.position - r.qd
        for i, axis in enumerate("xyz"):
            axes[row, 0].plot(r.t, e[:, i], color=f"C{i}", lw=1, label=f"q_{axis} - q_d{axis}")
        for i in range(2):
            axes[row, 1].plot(r.t, np.degrees(r.x[:, spec.PAYLOAD["gamma"]][:, i]), color=f"C{i + 3}", lw=1,
                              label=f"gamma_{i + 1}")
        axes[row, 0].set(title=f"{name}: position errors", xlabel="t [s]", ylabel="m")
        axes[row, 1].set(title=f"{name}: swing angles", xlabel="t [s]", ylabel="deg")
        for ax in axes[row]:
            _legend_outside(ax, fontsize=8)
            ax.grid(alpha=0.3)
    _finish(plt, fig, path)


def attitude_thrust_tension(res: Result, path: PathLike, title: str) -> None:
    """Attitude against its command, thrust, torque (its own axis) and, with a payload, the tether tension."""
    plt = _plt()
    has_payload = res.config.gains.has_payload
    n = 4 if has_payload else 3
    fig, axes = plt.subplots(1, n, figsize=(5 * n, 4))
    i0 = res.state_names.index("phi")
    for i, name in enumerate(("phi", "theta", "psi")):
        axes[0].plot(res.t, np.degrees(res.x[:, i0 + i]), color=f"C{i}", label=name)
        axes[0].plot(res.t, np.degrees(res.log("theta_c")[:, i]), "--", color=f"C{i}", label=f"{name}_c")
    axes[0].set(title=f"{title}: attitude vs command", xlabel="t [s]", ylabel="deg")
    axes[1].plot(res.t, res.log("F")[:, 0], label="F")
    axes[1].set(title="thrust", xlabel="t [s]", ylabel="N")
    for i, axis in enumerate("xyz"):
        axes[2].plot(res.t, res.log("tau")[:, i], label=f"tau_{axis}")
    axes[2].set(title="torque", xlabel="t [s]", ylabel="N m")
    if has_payload:
        axes[3].plot(res.t, res.tension, label="T")
        axes[3].set(title="tether tension", xlabel="t [s]", ylabel="N")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9)
    _finish(plt, fig, path)


def slack_events(res: Result, path: PathLike, title: str) -> None:
    """A hybrid tether's run: the tension and |p - q| against l, with its slack and re-tautening events."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    axes[0].plot(res.t, res.tension, label="T")
    axes[0].set(title=f"{title}: tether tension", ylabel="N")
    length = np.linalg.norm(res.log("payload_position") - res.position, axis=1)
    axes[1].plot(res.t, length, label="|p - q|")
    axes[1].axhline(res.config.params.l, color="k", lw=0.8, ls=":", label="l")
    axes[1].set(title="cable span", xlabel="t [s]", ylabel="m")
    for kind, color in (("slack", "C3"), ("taut", "C2")):
        times = [e["t"] for e in res.events if e["kind"] == kind]
        for ax in axes:
            for k, t in enumerate(times):
                ax.axvline(t, color=color, lw=0.8, ls="--", label=kind if k == 0 and ax is axes[0] else None)
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=9)
    _finish(plt, fig, path)


def sweep_histograms(t: Any, path: PathLike) -> None:
    """Histograms of a sweep's results (a pyarrow Table of usps.analysis.sweep): settling time, final error,
    max swing."""
    plt = _plt()
    conv = np.asarray(t.column("converged"))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    settle = np.asarray(t.column("settling_time"))[conv]
    axes[0].hist(settle, bins=40)
    axes[0].set(xlabel="settling time [s]", ylabel="runs", title=f"settling ({conv.sum()} of {len(conv)} converged)")
    err = np.asarray(t.column("final_error"))
    axes[1].hist(np.log10(np.maximum(err, 1e-16)), bins=40, color="C1")
    axes[1].set(xlabel="log10 final error [m]", ylabel="runs", title="final |q - q_d|")
    axes[2].hist(np.asarray(t.column("max_swing")), bins=40, color="C2")
    axes[2].set(xlabel="max |gamma| [rad]", ylabel="runs", title="max swing")  # the Parquet's and summary's unit
    from matplotlib.ticker import MaxNLocator

    for ax in axes:
        ax.grid(alpha=0.3)
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))  # counts of runs
    _finish(plt, fig, path)


def sweep_heatmap(t: Any, x_name: str, y_name: str, path: PathLike) -> None:
    """For a 2-D grid: the mean settling time (converged runs) and the converged fraction over the grid."""
    plt = _plt()
    x, y = np.asarray(t.column(x_name)), np.asarray(t.column(y_name))
    conv = np.asarray(t.column("converged"))
    settle = np.asarray(t.column("settling_time"))
    xs, ys = np.unique(x), np.unique(y)
    ix, iy = np.searchsorted(xs, x), np.searchsorted(ys, y)
    count = np.zeros((len(ys), len(xs)))
    ok = np.zeros_like(count)
    total = np.zeros_like(count)
    np.add.at(count, (iy, ix), 1)
    np.add.at(ok, (iy, ix), conv)
    np.add.at(total, (iy, ix), np.where(conv, settle, 0.0))
    mean = np.where(ok > 0, total / np.maximum(ok, 1), np.nan)
    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    dx = (xs[-1] - xs[0]) / max(len(xs) - 1, 1) or 1.0  # pixels centred on the grid values
    dy = (ys[-1] - ys[0]) / max(len(ys) - 1, 1) or 1.0
    extent = [xs[0] - dx / 2, xs[-1] + dx / 2, ys[0] - dy / 2, ys[-1] + dy / 2]
    titles = ("mean settling time [s] (blank: no run converged)", "converged fraction")
    for ax, data, label, title in ((axes[0], mean, "mean settling time [s]", titles[0]),
                                   (axes[1], ok / count, "converged fraction", titles[1])):
        im = ax.imshow(data, origin="lower", aspect="auto", extent=extent, interpolation="nearest")
        fig.colorbar(im, ax=ax, label=label)
        ax.set(xlabel=x_name, ylabel=y_name, title=title)
    _finish(plt, fig, path)


def reference(traj: Trajectory | Waypoints, path: PathLike, t_end: float | None = None, n: int = 600) -> None:
    """q_d and its four derivatives against time, one row per order (a Waypoints or a Trajectory)."""
    plt = _plt()
    def evaluate(ti: float) -> np.ndarray:
        return traj.eval(ti) if isinstance(traj, Waypoints) else bindings.lib().reference_at(traj, ti)[0]

    if t_end is None:
        t_end = traj.knots[-1] + 1.0 if isinstance(traj, Waypoints) else 30.0
    t = np.linspace(0.0, t_end, n)
    values = np.array([evaluate(ti) for ti in t])  # (n, 5, 3)
    labels = ["$q_d$ (m)", "$\\dot q_d$ (m/s)", "$\\ddot q_d$ (m/s$^2$)", "$q_d^{(3)}$ (m/s$^3$)",
              "$q_d^{(4)}$ (m/s$^4$)"]
    fig, axes = plt.subplots(5, 1, figsize=(7, 9), sharex=True)
    for k, ax in enumerate(axes):
        for axis, name in enumerate("xyz"):
            ax.plot(t, values[:, k, axis], label=name)
        ax.set_ylabel(labels[k])
        ax.grid(alpha=0.3)
    if hasattr(traj, "knots"):
        for ax in axes:
            for tk in traj.knots:
                ax.axvline(tk, color="k", lw=0.5, alpha=0.3)
    axes[0].legend(ncol=3)
    axes[-1].set_xlabel("t (s)")
    _finish(plt, fig, path)


def check_video(path: PathLike) -> None:
    """Refuses an .mp4 before any work when there is no encoder."""
    if str(path).endswith(".mp4"):
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:

            raise UspsError("--out", "an .mp4 needs an ffmpeg: pip install 'usps[video]' (or write a .gif)") from None


def animate(res: Result, path: PathLike, fps: int = 15, speed: float = 2.0, trail_s: float = 5.0,
            arm_scale: float = 2.0, progress: Progress | None = None) -> None:
    """The flight seen from the side (x-z) and from above (x-y): UAV body with its arms at its attitude,
    tether and payload, the target, the last trail_s seconds of trail and the time; `speed` times real time.
    Blitted 2-D frames written straight to the encoder: a 20 s flight renders in about 2 s. progress(done, total)
    is called per frame."""
    plt = _plt()
    t, q = res.t, res.position
    if len(t) < 2:
        raise ValueError("an animation needs at least two samples")
    frame_dt = speed / fps
    idx = np.unique(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, frame_dt)).clip(0, len(t) - 1))
    has_payload = res.config.gains.has_payload
    theta = res.x[:, spec.state_slices(has_payload)["Theta"]]
    # arms drawn arm_scale times their length (the scenario's [actuators] arm, else a 0.2 m one), so the attitude
    # reads at the scale of the flight; the legend says so
    arm_length = res.config.actuators.arm_length if res.config.actuators is not None else 0.2
    arm = arm_length * arm_scale
    rotors = np.array([[r.x, r.y, 0.0] for r in spec.ROTORS]) * arm / np.sqrt(2)
    if has_payload:
        n = np.array([convert.cable_direction(g) for g in res.x[:, spec.PAYLOAD["gamma"]]])
        p = q + res.config.params.l * n
        pts = np.vstack([q, p, res.qd])
    else:
        p = None
        pts = np.vstack([q, res.qd])
    lo, hi = pts.min(axis=0) - arm - 0.2, pts.max(axis=0) + arm + 0.2
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    views = ((0, 2, "side view (x-z)", "z [m]"), (0, 1, "top view (x-y)", "y [m]"))
    artists = []
    for ax, (i, j, title, ylabel) in zip(axes, views):
        ax.set(xlim=(lo[i], hi[i]), ylim=(lo[j], hi[j]), xlabel="x [m]", ylabel=ylabel, title=title, aspect="equal")
        ax.grid(alpha=0.3)
        ax.plot(res.qd[:, i], res.qd[:, j], "k--", lw=0.8, label="q_d")
        target, = ax.plot([], [], "kx", ms=10, mew=2, label="target q_d(t)")
        trail, = ax.plot([], [], "C0-", lw=1, alpha=0.6, label=f"UAV, last {trail_s:g} s")
        arms = [ax.plot([], [], "-", color=colour, lw=2.5, label=key)[0]
                for colour, key in (("C0", f"arm of rotors 1, 2 (CCW); {arm_length:g} m arms drawn {arm_scale:g}x"),
                                    ("C2", "arm of rotors 3, 4 (CW)"))]
        hub, = ax.plot([], [], "C0o", ms=5)
        tether, = ax.plot([], [], "k-", lw=1)
        payload, = ax.plot([], [], "C3o", ms=8, label="payload" if has_payload else None)
        ax.legend(loc="upper left", fontsize=8)
        artists.append((i, j, target, trail, arms, hub, tether, payload))
    clock = axes[0].text(0.98, 0.02, "", transform=axes[0].transAxes, ha="right", va="bottom", fontsize=11)
    fig.suptitle(f"{res.scenario}: {spec.controller(res.config.gains.equation).label}, {speed:g}x real time")
    fig.tight_layout()
    n_trail = max(1, int(round(trail_s / max(t[1] - t[0], 1e-9))))

    def frame(k: int) -> Any:
        s = idx[k]
        R = convert.rotation_from_euler(theta[s])
        ends = q[s] + rotors @ R.T  # rotor positions in the inertial frame: arms 1-2 and 3-4 cross at the hub
        out = []
        for i, j, target, trail, arms, hub, tether, payload in artists:
            target.set_data([res.qd[s, i]], [res.qd[s, j]])
            trail.set_data(q[max(0, s - n_trail):s + 1, i], q[max(0, s - n_trail):s + 1, j])
            for a, (r1, r2) in zip(arms, ((0, 1), (2, 3))):
                a.set_data([ends[r1, i], ends[r2, i]], [ends[r1, j], ends[r2, j]])
            hub.set_data([q[s, i]], [q[s, j]])
            if p is not None:
                tether.set_data([q[s, i], p[s, i]], [q[s, j], p[s, j]])
                payload.set_data([p[s, i]], [p[s, j]])
            out += [target, trail, *arms, hub, tether, payload]
        clock.set_text(f"t = {t[s]:5.1f} s")
        return out + [clock]

    # blitting while writing: the static figure is drawn once, each frame redraws only its moving artists
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)

    def frames() -> Any:
        for k in range(len(idx)):
            moving = frame(k)
            fig.canvas.restore_region(background)
            for a in moving:
                a.axes.draw_artist(a)
            yield np.asarray(fig.canvas.buffer_rgba())[..., :3]
            if progress:
                progress(k + 1, len(idx))

    with files.atomic_path(path) as tmp:
        write_video(tmp, frames(), fps, fig.canvas.get_width_height())
    plt.close(fig)


def write_video(path: PathLike, frames: Any, fps: int, size: tuple[int, int]) -> None:
    """RGB frames to an MP4 (the ffmpeg of imageio-ffmpeg, usps[video]) or an animated GIF (Pillow)."""
    if str(path).endswith(".mp4"):
        try:
            import imageio_ffmpeg
        except ImportError:

            raise UspsError("--out", "an .mp4 needs an ffmpeg: pip install 'usps[video]' (or write a .gif)") from None
        writer = imageio_ffmpeg.write_frames(str(path), size, fps=fps, quality=7, macro_block_size=1)
        writer.send(None)
        for f in frames:
            writer.send(np.ascontiguousarray(f).tobytes())
        writer.close()
        return
    from PIL import Image

    images = [Image.fromarray(f).quantize(colors=64, method=Image.Quantize.FASTOCTREE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                   loop=0)
