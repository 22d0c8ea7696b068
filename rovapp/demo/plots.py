"""Figures like the paper's Figs. 5–7 from a demo :class:`~rovapp.demo.trace.Trace`.

``trajectory.png`` top view of the path against the target path, ``depth.png`` depth against
time, ``sonar.png`` the ranges of three sector angles against time, ``confusion.png`` the
on-board confusion matrix, ``activations.png`` each behaviour's activation against time (one
value per trace sample) over the mission phases. matplotlib is imported here only (a
dev/plotting dependency).
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rovapp.demo.trace import Trace, TraceSample

__all__ = ["phase_spans", "target_path", "write_plots"]


def target_path(
    length_x: float, width_y: float, wall_distance: Mapping[int, float]
) -> tuple[list[float], list[float]]:
    """The rectangle at d_w from each wall (1: x = L, 2: y = W, 3: x = 0, 4: y = 0), closed."""
    x_hi, y_hi = length_x - wall_distance[1], width_y - wall_distance[2]
    x_lo, y_lo = wall_distance[3], wall_distance[4]
    xs = [x_hi, x_hi, x_lo, x_lo, x_hi]
    ys = [y_lo, y_hi, y_hi, y_lo, y_lo]
    return xs, ys


def phase_spans(samples: Sequence[TraceSample]) -> list[tuple[str, float, float]]:
    """``(phase, start, end)`` of each run of equal phases in ``samples`` (unknown: skipped)."""
    spans: list[tuple[str, float, float]] = []
    for prev, cur in itertools.pairwise(samples):
        if not prev.phase:
            continue
        if spans and spans[-1][0] == prev.phase and spans[-1][2] == prev.t:
            spans[-1] = (prev.phase, spans[-1][1], cur.t)
        else:
            spans.append((prev.phase, prev.t, cur.t))
    return spans


def _activations(ax: Any, trace: Trace) -> None:
    """Each behaviour's activation over time, the mission phases shaded behind."""
    import matplotlib  # noqa: PLC0415 - see write_plots

    pastel = matplotlib.colormaps["Pastel1"]
    colours: dict[str, Any] = {}
    for phase, start, end in phase_spans(trace.samples):
        first = phase not in colours
        colours.setdefault(phase, pastel(len(colours) % pastel.N))
        label = phase if first else None
        ax.axvspan(start, end, color=colours[phase], alpha=0.5, lw=0, label=label)
    names = list(dict.fromkeys(n for _, acts in trace.activations for n in acts))
    t = [p[0] for p in trace.activations]
    for i, name in enumerate(names):
        # a little apart, so behaviours with equal activations stay visible
        offset = 0.012 * (i - (len(names) - 1) / 2)
        ax.plot(
            t,
            [acts.get(name, float("nan")) + offset for _, acts in trace.activations],
            lw=1,
            color="k" if i == 0 else f"C{i % 10}",
            ls=("-", "--", "-.", ":")[i % 4],
            label=name,
        )
    floor = trace.behaviours.min_activation
    ax.axhline(floor, color="grey", lw=0.8, ls=":")
    ax.set_ylim(-0.05, 1.08)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"activation (active from {floor:g})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    ax.set_title("Behaviour activations (lines drawn 0.01 apart; shaded: mission phase)")


def write_plots(
    trace: Trace,
    out: Path,
    *,
    tank: tuple[float, float],
    wall_distance: Mapping[int, float],
    confusion: Sequence[Sequence[int]],
) -> list[Path]:
    """Write the five figures into ``out``; returns their paths."""
    import matplotlib  # noqa: PLC0415 - optional (dev extra); only `--out` needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    out.mkdir(parents=True, exist_ok=True)
    s = trace.samples
    t = [p.t for p in s]
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)

    # Top view, north (+x) up: plot y (east) on the horizontal axis, x on the vertical.
    fig, ax = plt.subplots(figsize=(6, 6))
    tx, ty = target_path(tank[0], tank[1], wall_distance)
    ax.plot(ty, tx, "r-", lw=1.5, label="target path")
    depths = sorted({round(p.depth_ref_m, 2) for p in s if p.depth_ref_m == p.depth_ref_m})
    for i, d in enumerate(depths):
        pts = [p for p in s if round(p.depth_ref_m, 2) == d]
        ax.plot(
            [p.y for p in pts],
            [p.x for p in pts],
            "o",
            ms=1.2,
            color=f"C{i}",
            label=f"ROV at d_ref={d:g} m",
        )
    ax.plot([0, tank[1], tank[1], 0, 0], [0, 0, tank[0], tank[0], 0], "k-", lw=2)
    ax.set_xlabel("y east (m)")
    ax.set_ylabel("x north (m)")
    ax.set_aspect("equal")
    ax.legend(loc="center", fontsize=8)
    ax.set_title("Trajectory (top view)")
    save(fig, "trajectory.png")

    fig, ax = plt.subplots(figsize=(8, 3))
    ax.plot(t, [p.z for p in s], "b-", lw=1, label="depth")
    ax.plot(t, [p.depth_ref_m for p in s], "r--", lw=1, label="d_ref")
    ax.invert_yaxis()
    ax.set_xlabel("time (s)")
    ax.set_ylabel("depth (m)")
    ax.legend()
    save(fig, "depth.png")

    fig, ax = plt.subplots(figsize=(8, 3))
    angles = trace.angles_deg
    for want in (172.0, 156.0, 148.0):
        if want in angles:
            k = angles.index(want)
            ax.plot(
                t,
                [p.ranges_m[k] if len(p.ranges_m) > k else float("nan") for p in s],
                lw=0.8,
                label=f"{want:g}°",
            )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("range (m)")
    ax.legend()
    ax.set_title("Sonar ranges")
    save(fig, "sonar.png")

    fig, ax = plt.subplots(figsize=(4, 4))
    ax.imshow(confusion, cmap="Blues")
    for i in range(2):
        for j in range(2):
            ax.text(j, i, str(confusion[i][j]), ha="center", va="center")
    ax.set_xticks([0, 1], ["wall", "corner"])
    ax.set_yticks([0, 1], ["wall", "corner"])
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title("On-board classification")
    save(fig, "confusion.png")

    fig, ax = plt.subplots(figsize=(11, 3.5))
    _activations(ax, trace)
    save(fig, "activations.png")
    return written
