"""The paper's figures (Figs 7-16) from simulation results; used by the CLI and the notebooks.

Every function returns a matplotlib Figure; :func:`save_figure` writes it as PNG and SVG.
Errors are shown in millimetres, the disturbance onset is marked.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

CONTROLLER_LABELS = {
    "ctc": "Computed torque controller",
    "rbfn_weights": "Proposed (output weights tuned only)",
    "rbfn_full": "Proposed (fully tuned)",
}
CONTROLLER_STYLES = {
    "ctc": dict(color="tab:red", linestyle="--"),
    "rbfn_weights": dict(color="tab:green", linestyle="-."),
    "rbfn_full": dict(color="tab:blue", linestyle="-"),
}
# Typical units shown in the parameter figures (1-based, as the paper labels them); off the
# grid diagonal so that the two centre coordinates of a unit differ.
TYPICAL_UNITS = (2, 9, 13, 20, 24)


def _label(result) -> str:
    return CONTROLLER_LABELS.get(result.scenario.controller.kind, result.scenario.name)


def _style(result) -> dict:
    return CONTROLLER_STYLES.get(result.scenario.controller.kind, {})


def _mark_disturbance(ax, result) -> None:
    d = result.scenario.plant.disturbance
    if any(d.magnitude_Nm) and 0 <= d.start_time_s <= result.scenario.duration_s:
        ax.axvline(d.start_time_s, color="0.5", linewidth=0.8, linestyle=":")
        ax.annotate(
            "disturbance on",
            (d.start_time_s, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -12),
            textcoords="offset points",
            fontsize=8,
            color="0.35",
        )


def plot_paths(results: Mapping[str, object], *, title: str = "") -> plt.Figure:
    """Desired and actual end-effector paths in the XY plane (Figs 7 and 12)."""
    fig, ax = plt.subplots(figsize=(5.5, 5))
    first = next(iter(results.values()))
    ax.plot(first.p_d[:, 0], first.p_d[:, 1], color="k", linewidth=2.5, alpha=0.35,
            label="Desired trajectory")
    for result in results.values():
        ax.plot(result.p[:, 0], result.p[:, 1], linewidth=1.0, label=_label(result),
                **_style(result))
    start = first.scenario.initial_point_m
    ax.plot(*start, "ko", markersize=4)
    ax.annotate("start", start, xytext=(4, 4), textcoords="offset points", fontsize=8)
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title)
    fig.tight_layout()
    return fig


def plot_errors(results: Mapping[str, object], *, title: str = "") -> plt.Figure:
    """End-effector tracking errors in X and Y, mm, against time (Figs 8 and 13)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for k, (ax, axis) in enumerate(zip(axes, "XY", strict=True)):
        for result in results.values():
            error_mm = 1e3 * (result.p[:, k] - result.p_d[:, k])
            ax.plot(result.t, error_mm, linewidth=0.9, label=_label(result), **_style(result))
        _mark_disturbance(ax, next(iter(results.values())))
        ax.set_ylabel(f"{axis}-direction error [mm]")
        ax.grid(True, alpha=0.3)
    # The legend sits above the axes, where it hides neither the start transient nor the
    # disturbance marker, whatever the run's length.
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="upper center", ncol=len(labels),
               bbox_to_anchor=(0.5, 0.955 if title else 1.0), frameon=False)
    axes[-1].set_xlabel("Time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 1, 0.93 if title else 0.96))
    return fig


def plot_rbfn_parameters(result, which: str, *, units=TYPICAL_UNITS, title: str = "") -> plt.Figure:
    """Typical weights, centres or variances of RBFN 1 and 2 over time (Figs 9-11, 14-16)."""
    if result.rbfn_parameters is None:
        raise ValueError(f"{result.scenario.name}: no RBFN parameters (controller is CTC)")
    W, c, sigma = result.rbfn_arrays()
    num_joints = W.shape[1]
    fig, axes = plt.subplots(1, num_joints, figsize=(10, 4), sharex=True)
    names = {"weights": "output weights", "centres": "centres", "sigmas": "variances"}
    if which not in names:
        raise ValueError(f"which = {which!r}: expected one of {', '.join(names)}")
    for i, ax in enumerate(np.atleast_1d(axes)):
        for j in units:
            if which == "weights":
                ax.plot(result.rbfn_t, W[:, i, j - 1], label=f"W{i + 1},{j}")
            elif which == "sigmas":
                ax.plot(result.rbfn_t, sigma[:, i, j - 1], label=f"σ{i + 1},{j}")
            else:
                line = ax.plot(result.rbfn_t, c[:, i, j - 1, 0], label=f"c{i + 1},{j} (e)")[0]
                ax.plot(result.rbfn_t, c[:, i, j - 1, 1], linestyle="--", color=line.get_color(),
                        label=f"c{i + 1},{j} (ė)")
        _mark_disturbance(ax, result)
        ax.set_xlabel("Time [s]")
        unit = {"weights": "[N m]", "centres": "[rad, rad/s]", "sigmas": "[-]"}[which]
        ax.set_ylabel(f"RBFN {i + 1} {names[which]} {unit}")
        ax.ticklabel_format(axis="y", useOffset=False)  # values, not offsets from 0.141
        ax.grid(True, alpha=0.3)
        # below the axes: it hides no curve and no marker (and is placed without the slow
        # search of loc="best" over every sample)
        ax.legend(fontsize=7, ncol=len(units), loc="upper center", bbox_to_anchor=(0.5, -0.16),
                  frameon=False, columnspacing=1.0, handlelength=1.5)
    fig.suptitle(title or f"{result.scenario.name}: {names[which]}")
    fig.tight_layout()
    return fig


def save_figure(fig: plt.Figure, stem: str | Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg``; returns the paths and closes the figure."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    paths = []
    for ext in ("png", "svg"):
        path = stem.with_suffix(f".{ext}")
        fig.savefig(path, dpi=150)
        paths.append(path)
    plt.close(fig)
    return paths


PAPER_FIGURES = {"linear": (7, 8, 9, 10, 11), "circle": (12, 13, 14, 15, 16)}


def family_figures(prefix: str, cases: Mapping[str, object], out_dir: str | Path) -> list[Path]:
    """The paper's five figures of one path (``prefix`` 'linear' or 'circle') from its cases."""
    out_dir = Path(out_dir)
    path_fig, err_fig, w_fig, c_fig, s_fig = PAPER_FIGURES[prefix]
    written = save_figure(
        plot_paths(cases, title=f"Fig. {path_fig}: {prefix} trajectory tracking"),
        out_dir / f"fig{path_fig:02d}_{prefix}_paths",
    )
    written += save_figure(
        plot_errors(cases, title=f"Fig. {err_fig}: {prefix} tracking errors"),
        out_dir / f"fig{err_fig:02d}_{prefix}_errors",
    )
    full = cases.get(f"{prefix}_full")
    if full is not None:
        for number, which in zip((w_fig, c_fig, s_fig), ("weights", "centres", "sigmas"),
                                 strict=True):
            written += save_figure(
                plot_rbfn_parameters(
                    full, which, title=f"Fig. {number}: {prefix}, fully tuned, {which}"
                ),
                out_dir / f"fig{number:02d}_{prefix}_{which}",
            )
    return written


def family_cases(results: Mapping[str, object], prefix: str) -> dict:
    """The cases of ``results`` on the path ``prefix`` (keys ``prefix_*``), in order."""
    return {k: v for k, v in results.items() if k.startswith(prefix + "_")}


def paper_figures(results: Mapping[str, object], out_dir: str | Path) -> list[Path]:
    """Figs 7-16 of the paper from the six cases' results (keys as in ``PAPER_CASES``)."""
    written = []
    for prefix in PAPER_FIGURES:
        cases = family_cases(results, prefix)
        if cases:
            written += family_figures(prefix, cases, out_dir)
    return written


def plot_activation_surface(
    centres,
    sigma,
    weights=None,
    *,
    e_range_rad: tuple[float, float] = (-1.5, 1.5),
    edot_range_rad_s: tuple[float, float] = (-1.5, 1.5),
    resolution: int = 151,
    trajectory=None,
    title: str = "",
) -> plt.Figure:
    """One RBF network over its input plane (e, edot): the activations and, given weights, y.

    ``centres`` (L, 2) [rad, rad/s], ``sigma`` (L,) and ``weights`` (L,) [N m] are one joint's
    parameters (e.g. ``RbfnBank.unpack(x)[k][joint]``). The left panel is the sum of the
    Gaussian activations sum_j R_j(e, edot) with the centres marked, the right one the network
    output y = W^T R (N m). ``trajectory`` (N, 2), if given, is drawn over both panels (e.g. a
    run's (e, edot), to see which units it reaches).
    """
    from ..systems.rbfn_bank import activations

    centres = np.asarray(centres, dtype=float).reshape(-1, 2)
    sigma = np.asarray(sigma, dtype=float).reshape(-1)
    e = np.linspace(*e_range_rad, resolution)
    edot = np.linspace(*edot_range_rad_s, resolution)
    E, Edot = np.meshgrid(e, edot)
    R = activations(np.stack([E, Edot], axis=-1), centres, sigma)  # (res, res, L)
    panels = [("Σ activations R_j [-]", R.sum(axis=-1), "viridis")]
    if weights is not None:
        y = R @ np.asarray(weights, dtype=float).reshape(-1)
        panels.append(("network output y = Wᵀ R [N m]", y, "coolwarm"))
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.4), squeeze=False)
    for ax, (label, values, cmap) in zip(axes[0], panels, strict=True):
        mesh = ax.pcolormesh(E, Edot, values, shading="auto", cmap=cmap)
        fig.colorbar(mesh, ax=ax, label=label)
        ax.plot(centres[:, 0], centres[:, 1], "k+", markersize=7, label="centres c_j")
        if trajectory is not None:
            tr = np.asarray(trajectory, dtype=float)
            ax.plot(tr[:, 0], tr[:, 1], color="magenta", linewidth=1.2, label="run (e, ė)")
        ax.set_xlim(*e_range_rad)
        ax.set_ylim(*edot_range_rad_s)
        ax.set_xlabel("joint error e [rad]")
        ax.set_ylabel("error rate ė [rad/s]")
        ax.set_aspect("equal")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(title or "RBF network over its input (e, ė)")
    fig.tight_layout()
    return fig


def plot_joint_references(t, q_d, v_d, vdot_d, *, title: str = "") -> plt.Figure:
    """Desired active-joint angles, velocities and accelerations against time (per joint)."""
    t = np.asarray(t, dtype=float)
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    rows = (
        (np.degrees(np.asarray(q_d)), "θ_d [deg]"),
        (np.asarray(v_d), "θ̇_d [rad/s]"),
        (np.asarray(vdot_d), "θ̈_d [rad/s²]"),
    )
    for ax, (values, label) in zip(axes, rows, strict=True):
        for i in range(values.shape[1]):
            ax.plot(t, values[:, i], label=f"active joint a{i + 1}")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("Time [s]")
    axes[0].set_title(title or "Joint references from the task-space path (exact IK)")
    fig.tight_layout()
    return fig


def plot_wire_timing(runs: Mapping[str, Mapping], *, period_s: float,
                     title: str = "") -> plt.Figure:
    """The wire's timing (docs/hardware.md, "On the wire"), one colour per run (``runs``:
    label -> its arrays). Top: the controller's step time per status (us) against the robot's
    time, the period dashed. Bottom: each command's slack on the robot's clock, its sample's
    application minus its arrival (ms): below zero the command came late and the robot held
    an older one. Arrays: ``t_step`` (s) and ``step_s``; ``t_slack`` (s) and ``slack_s``."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    for k, (label, run) in enumerate(runs.items()):
        colour = f"C{k}"
        # one point a sample: rasterised, so that the SVG stays small
        top.plot(run["t_step"], 1e6 * np.asarray(run["step_s"]), ".", markersize=1.5,
                 color=colour, label=label, rasterized=True)
        slack = 1e3 * np.asarray(run["slack_s"])
        bottom.plot(run["t_slack"], slack, ".", markersize=1.5, color=colour, rasterized=True)
        late = slack < 0
        bottom.plot(np.asarray(run["t_slack"])[late], slack[late], "x", markersize=4,
                    color=colour, rasterized=True)
    top.axhline(1e6 * period_s, color="k", linewidth=0.8, linestyle="--")
    top.annotate("period", (0.0, 1e6 * period_s), xytext=(2, 2), textcoords="offset points",
                 fontsize=8)
    top.set_yscale("log")
    top.set_ylabel("controller step [us]")
    top.legend(fontsize=7, markerscale=6, loc="upper right", ncol=2)
    bottom.axhline(0.0, color="k", linewidth=0.8)
    bottom.set_ylabel("command slack [ms]\n(< 0: late, x)")
    bottom.set_xlabel("robot time [s]")
    fig.suptitle(title or "the controller on the wire: step time and lateness")
    fig.tight_layout()
    return fig
