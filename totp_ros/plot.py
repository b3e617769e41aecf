"""The picture of one retimed path: its phase plane, and its joint limits over time.

Left, the (s, sd) plane as Modern Robotics 9.4 draws it: the maximum velocity curve (MVC) with
its acceleration/effort part and its velocity-limit part told apart, the inadmissible region
above it, the region from which the end can no longer be reached (above the backward
deceleration envelope), the forward integral curves of maximum acceleration, the switch points
by kind, the time-optimal profile, and motion cones [L, U] at a few points. Right, the ratio of
each joint's |velocity|, |acceleration| and effort to its limit over time, the binding joint
named.

Headless: the figure is drawn on matplotlib's Agg canvas, whatever MPLBACKEND says.
"""
from __future__ import annotations

import pathlib
from dataclasses import replace

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, Polygon

from .core.check import cartesian_ratios
from .core.constraints import Rows, is_cartesian, path_rows
from .core.jerk import JerkProfile
from .core.limits import JointLimits
from .core.phase_plane import max_velocity_curve
from .core.retimer import RetimeResult, Retimer
from .core.sampling import evaluate, uniform_times

# Samples in time for the right-hand panels (independent of the result's sample period, which
# may be one point per waypoint).
TIME_SAMPLES = 1000
# Motion cones are drawn at this many positions along s, at these fractions of the local MVC.
CONE_POSITIONS = 5
CONE_LEVELS = (0.35, 0.85)
CONE_LENGTH_PX = 24.0
# A ratio to a limit at least this large counts as binding in the right-hand panels.
BINDING_RATIO = 0.99
# A row without sdd term counts as met within this fraction of its size (float64 rounding).
ROW_RELATIVE_TOLERANCE = 1e-9
# A forward curve within this fraction of the MVC has reached it (and ends there).
TOUCH_TOLERANCE = 1e-6
# Switch points of one limit closer than this along s share one label: a profile sliding along
# a bending link-speed curve touches it at dozens of grid points in a row.
LABEL_GAP = 0.1

SWITCH_STYLE = {  # kind: (marker, colour, legend text)
    "velocity_limit": ("o", "tab:blue", "switch point: on the velocity-limit curve"),
    "tangent": ("^", "tab:red", "switch point: tangent to the MVC"),
    "discontinuous": ("s", "tab:purple", "switch point: MVC discontinuity"),
    "zero_inertia": ("D", "tab:brown", "switch point: zero inertia"),
}
VELOCITY_COLOUR, DYNAMIC_COLOUR, CARTESIAN_COLOUR = "tab:blue", "tab:red", "tab:cyan"
LINK_STYLES = ("-", "--", "-.", ":")  # the Cartesian limits' lines over time, in turn
BACKWARD_COLOUR, FORWARD_COLOUR, CONE_COLOUR = "tab:orange", "tab:green", "tab:purple"
BLEND_COLOUR = "gold"  # where the path runs on a corner blend
JERK_COLOUR = "magenta"


def plot_result(result: RetimeResult, retimer: Retimer, output_path, robot_name: str, *,
                limits: JointLimits | None = None, dpi: int = 100) -> pathlib.Path:
    """Draw `result` (retimed by `retimer`) to a PNG at `output_path`; returns the path.

    `limits`: the limits the result was retimed under, i.e. retimer.limits.scaled(...) when the
    retime call used scaling factors; default retimer.limits. Raises ValueError when the
    result's MVC does not come from these limits (a picture against the wrong limits would
    mislead). The picture is 15 x 8 inches at `dpi`.
    """
    limits = retimer.limits if limits is None else limits
    jerk_limited = result if isinstance(result.profile, JerkProfile) else None
    if jerk_limited is not None:  # the phase plane of the jerk-free optimum it started from
        result = replace(result, profile=result.profile.free)
    profile = result.profile
    q, dq, ddq = result.path.derivatives(profile.s)
    rows = path_rows(limits, retimer.dynamics, q, dq, ddq)
    mvc = max_velocity_curve(rows)[0]
    if not np.allclose(mvc, profile.mvc, rtol=1e-6, atol=1e-12):
        raise ValueError("plot_result: the result was not retimed under these limits; pass "
                         "limits=retimer.limits.scaled(<the scaling factors of the retime call>)")

    fig = Figure(figsize=(15, 8), dpi=dpi)
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.55, 1), left=0.05, right=0.865, top=0.875,
                            bottom=0.2, wspace=0.14, hspace=0.32)
    plane = fig.add_subplot(grid[:, 0])
    panels = [fig.add_subplot(grid[k, 1]) for k in range(3)]
    for panel in panels[1:]:
        panel.sharex(panels[0])
    _phase_plane(plane, result, rows, limits)
    if jerk_limited is not None:
        _jerk_limited_curve(plane, jerk_limited.profile)
        result = jerk_limited
    _limits_over_time(panels, result, retimer, limits)
    given = len(result.path.waypoint_knots)
    kind = "jerk-limited" if jerk_limited is not None else "time-optimal"
    fig.suptitle(f"{robot_name}: {kind} retiming of {given} waypoints ({limits.dof} "
                 f"joints)   duration {result.duration:.3f} s   solve time "
                 f"{result.solve_time * 1e3:.0f} ms", fontsize=15, fontweight="bold", y=0.985)
    fig.text(0.5, 0.935, _scaling_note(retimer.limits, limits), ha="center", fontsize=11)
    out = pathlib.Path(output_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def _jerk_limited_curve(ax, profile: JerkProfile) -> None:
    """The jerk-limited profile over the jerk-free one's phase plane."""
    ax.plot(profile.s, profile.sd, color=JERK_COLOUR, lw=2.0, zorder=8)
    ax.legend(handles=[Line2D([], [], color="black", lw=3.2, label="jerk-free optimum"),
                       Line2D([], [], color=JERK_COLOUR, lw=2.0, label="jerk-limited profile")],
              loc="upper right", fontsize=9.5)
    ax.text(0.01, 0.99, f"jerk-limited: {profile.duration:.4f} s (jerk-free "
            f"{profile.free.duration:.4f} s, {profile.duration / profile.free.duration - 1:+.2%})",
            transform=ax.transAxes, ha="left", va="top", fontsize=10, color=JERK_COLOUR,
            bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6", alpha=0.9), zorder=11)


def _scaling_note(unscaled: JointLimits, limits: JointLimits) -> str:
    """'limits scaled: effort x 0.65' where `limits` are `unscaled` scaled, else 'limits as
    configured (no scaling)'."""
    parts = []
    for kind in ("velocity", "acceleration", "effort"):
        base, now = getattr(unscaled, kind), getattr(limits, kind)
        finite = np.isfinite(base) & (base > 0)
        factor = float(np.median(now[finite] / base[finite])) if finite.any() else 1.0
        if abs(factor - 1.0) > 1e-9:
            parts.append(f"{kind} x {factor:.3g}")
    return f"limits scaled: {', '.join(parts)}" if parts else "limits as configured (no scaling)"


# ----------------------------------------------------------------------------------------------
# The phase plane


def sdd_bounds(rows: Rows, i, x) -> tuple[np.ndarray, np.ndarray]:
    """L and U, the least and greatest admissible sdd (1/s^2), at grid points i and x = sd^2.

    i (P,) indices into the rows' grid, x (P,). Where a row without sdd term (a velocity limit)
    is violated, or the rows contradict each other, L > U: the point is inadmissible.
    """
    i, x = np.atleast_1d(i), np.atleast_1d(np.asarray(x, dtype=float))
    rest = rows.b[i] * x[:, None] + rows.d[i] * np.sqrt(x)[:, None] + rows.c[i]
    return _solve_rows(rows.a[i], rest, rows.lo[i], rows.hi[i])


def _solve_rows(alpha, beta, lo, hi) -> tuple[np.ndarray, np.ndarray]:
    """The range [least, greatest] of v with lo <= alpha v + beta <= hi for every row (last
    axis); least > greatest where there is none. A row with alpha = 0 only checks
    lo <= beta <= hi, within rounding (on the velocity-limit curve it holds with equality)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        safe = np.where(alpha == 0, 1.0, alpha)
        below, above = (lo - beta) / safe, (hi - beta) / safe
        upper = np.where(alpha > 0, above, np.where(alpha < 0, below, np.inf))
        lower = np.where(alpha > 0, below, np.where(alpha < 0, above, -np.inf))
    slack = ROW_RELATIVE_TOLERANCE * (np.abs(beta) + np.where(np.isfinite(hi), np.abs(hi), 0.0))
    violated = ((alpha == 0) & ((beta < lo - slack) | (beta > hi + slack))).any(axis=-1)
    return (np.where(violated, np.inf, lower.max(axis=-1, initial=-np.inf)),
            np.where(violated, -np.inf, upper.min(axis=-1, initial=np.inf)))


def forward_curve(s: np.ndarray, rows: Rows, mvc: np.ndarray, start: int,
                  x_start: float) -> tuple[np.ndarray, np.ndarray]:
    """The integral curve of maximum acceleration U from (s[start], x_start), until it leaves the
    admissible region (reaches or crosses the MVC, or no step is admissible) or the end. A
    curve that starts on the MVC (where the profile leaves it) goes on while it stays there.

    Steps as the solver's segments do: sdd constant over a step and every row met at both of
    its ends, so the curve matches the profile wherever the profile accelerates at U, kinks of
    the MVC included. (The sd term of a motor model is frozen at the step's start.)
    Returns (s, x) arrays.
    """
    xs = [x_start]
    for i in range(start, len(s) - 1):
        x = xs[-1]
        y_low, y_high = _step_range(rows, i, x, 2 * (s[i + 1] - s[i]))
        if y_high < y_low - 1e-9 * max(x, 1e-12):
            break
        if y_high > mvc[i + 1] * (1 + TOUCH_TOLERANCE):
            # stop on the MVC where the straight step crosses it
            over, under = y_high - mvc[i + 1], mvc[i] - x
            f = under / (under + over) if under + over > 0 else 0.0
            xs.append(x + f * (y_high - x))
            return np.concatenate([s[start:i + 1], [s[i] + f * (s[i + 1] - s[i])]]), np.array(xs)
        xs.append(min(y_high, mvc[i + 1]))
        if y_high >= mvc[i + 1] * (1 - TOUCH_TOLERANCE) and x < mvc[i] * (1 - TOUCH_TOLERANCE):
            break  # reached the MVC from below: the curve ends there, as the notes draw it
    return s[start:start + len(xs)], np.array(xs)


def _step_range(rows: Rows, i: int, x: float, two_ds: float) -> tuple[float, float]:
    """Least and greatest x_{i+1} reachable from x_i = x with constant sdd = (x_{i+1} - x) / two_ds
    and every row met at s_i and at s_{i+1}: each row is lo <= alpha x_{i+1} + beta <= hi."""
    sd = np.sqrt(x)
    alpha = np.concatenate([rows.a[i] / two_ds, rows.a[i + 1] / two_ds + rows.b[i + 1]])
    beta = np.concatenate([-rows.a[i] * x / two_ds + rows.b[i] * x + rows.d[i] * sd + rows.c[i],
                           -rows.a[i + 1] * x / two_ds + rows.d[i + 1] * sd + rows.c[i + 1]])
    lo, hi = np.concatenate([rows.lo[i], rows.lo[i + 1]]), np.concatenate([rows.hi[i],
                                                                           rows.hi[i + 1]])
    least, greatest = _solve_rows(alpha, beta, lo, hi)
    return max(float(least), 0.0), float(greatest)


def _subset(rows: Rows, keep: np.ndarray) -> Rows:
    return Rows(*(getattr(rows, f)[:, keep] for f in "a b d c lo hi".split()),
                labels=tuple(label for label, k in zip(rows.labels, keep) if k))


def _part_of_mvc(rows: Rows, keep: np.ndarray) -> np.ndarray:
    """sd (K,) on the MVC of the rows `keep` (R,) selects alone; inf where they cap nothing."""
    if not keep.any():
        return np.full(rows.a.shape[0], np.inf)
    return np.sqrt(max_velocity_curve(_subset(rows, keep))[0])


def _phase_plane(ax, result: RetimeResult, rows: Rows, limits: JointLimits) -> None:
    profile = result.profile
    s, sd = profile.s, profile.sd
    velocity_row = np.array([label.endswith(" velocity") for label in rows.labels], dtype=bool)
    cartesian_row = np.array([is_cartesian(label) for label in rows.labels], dtype=bool)
    sd_velocity = _part_of_mvc(rows, velocity_row)
    sd_cartesian = _part_of_mvc(rows, cartesian_row)
    sd_dynamic = _part_of_mvc(rows, ~velocity_row & ~cartesian_row)
    sd_mvc = np.sqrt(profile.mvc)
    sd_back = np.sqrt(profile.controllable)

    peak = float(sd.max())
    finite_mvc = sd_mvc[np.isfinite(sd_mvc)]
    top = 1.45 * peak if len(finite_mvc) == 0 else min(max(1.3 * peak, float(
        np.median(finite_mvc)) * 1.1), 2.2 * peak)
    top = max(top, 1e-6)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, top)

    # regions: above the MVC nothing is admissible; between the backward envelope and the MVC
    # every limit holds, but the end can no longer be reached without breaking one.
    mvc_clip = np.minimum(sd_mvc, top * 2)
    ax.fill_between(s, mvc_clip, top * 2, color="0.55", alpha=0.45, lw=0, zorder=1)
    ax.fill_between(s, np.minimum(sd_back, mvc_clip), mvc_clip, color=BACKWARD_COLOUR,
                    alpha=0.13, lw=0, zorder=1)

    # the parts of the MVC: solid where each one is the MVC, thin dotted where it is not
    parts = ((sd_velocity, VELOCITY_COLOUR), (sd_cartesian, CARTESIAN_COLOUR),
             (sd_dynamic, DYNAMIC_COLOUR))
    lowest = np.min([curve for curve, _ in parts], axis=0)
    for curve, colour in parts:
        ax.plot(s, np.where(curve <= lowest, curve, np.nan), color=colour, lw=2.4, zorder=4)
        ax.plot(s, curve, color=colour, lw=1.0, ls=":", zorder=3)

    # backward deceleration envelope, forward acceleration curves, the profile
    # (drawn over the profile: where they coincide, the profile is bang-bang on that curve)
    ax.plot(s, sd, color="black", lw=3.2, zorder=6)
    ax.plot(s, sd_back, color=BACKWARD_COLOUR, lw=1.5, ls=(0, (4, 2)), zorder=7)
    for start, x0 in _forward_starts(profile):
        fs, fx = forward_curve(s, rows, profile.mvc, start, x0)
        if len(fs) > 2:
            ax.plot(fs, np.sqrt(fx), color=FORWARD_COLOUR, lw=1.5, ls=(0, (4, 2)), zorder=7)

    # switch points, with the limit that binds there
    kinds = []
    labelled = (None, -np.inf)  # the last label written, and where
    for point in profile.switch_points:
        marker, colour, _ = SWITCH_STYLE.get(point.kind, ("X", "black", point.kind))
        ax.plot(point.s, point.sd, marker=marker, ms=11, mfc=colour, mec="black", mew=1.2,
                ls="none", zorder=9)
        kinds.append(point.kind)
        label = _switch_label(point, rows, profile, limits)
        if label == labelled[0] and point.s - labelled[1] < LABEL_GAP:
            continue
        labelled = (label, point.s)
        ax.annotate(label, (point.s, point.sd),
                    xytext=(0, 14), textcoords="offset points", ha="center", fontsize=8.5,
                    zorder=10, bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="0.6",
                                         alpha=0.85))

    _motion_cones(ax, rows, profile, top)

    # where the caller's waypoints lie along s
    knots, source = result.path.knots, result.path.source_index
    for knot in knots[1:-1]:
        ax.axvline(knot, color="0.75", lw=0.8, zorder=0)
    waypoint_axis = ax.secondary_xaxis("top")
    given = source >= 0
    waypoint_axis.set_xticks(knots[given], [str(k) for k in source[given]], fontsize=8)
    waypoint_axis.set_xlabel("waypoint", fontsize=9, labelpad=2)
    blends = result.path.blend_intervals  # corners cut by blends (path_interpolation blend)
    for start, end in blends:
        ax.axvspan(start, end, color=BLEND_COLOUR, alpha=0.18, lw=0, zorder=0)

    ax.set_xlabel("path position s (1: the whole path)", fontsize=11)
    ax.set_ylabel("path velocity ṡ = ds/dt (1/s)", fontsize=11)
    ax.set_title("phase plane (s, ṡ)", fontsize=12, loc="left")
    handles = [
        Line2D([], [], color="black", lw=3.2, label="time-optimal profile ṡ(s)"),
        Line2D([], [], color=DYNAMIC_COLOUR, lw=2.4, label="MVC: acceleration / effort limits"),
        Line2D([], [], color=VELOCITY_COLOUR, lw=2.4, label="MVC: joint velocity limits"),
    ] + ([Line2D([], [], color=CARTESIAN_COLOUR, lw=2.4,
                 label="MVC: Cartesian limits (link speeds, acceleration)")]
         if cartesian_row.any() else []) + [
        Line2D([], [], color="0.3", lw=1.0, ls=":", label="same curves where not the MVC"),
        Patch(color="0.55", alpha=0.45, label="inadmissible: L > U (above the MVC)"),
        Patch(color=BACKWARD_COLOUR, alpha=0.25, label="admissible, but the end is out of reach"),
        Line2D([], [], color=BACKWARD_COLOUR, lw=1.5, ls=(0, (4, 2)),
               label="backward integral curves (max deceleration L)"),
        Line2D([], [], color=FORWARD_COLOUR, lw=1.5, ls=(0, (4, 2)),
               label="forward integral curves (max acceleration U)"),
        Patch(fc=CONE_COLOUR, alpha=0.45, ec=CONE_COLOUR, label="motion cones: directions "
              "(ṡ, s̈), L ≤ s̈ ≤ U"),
    ]
    if len(blends):
        handles.append(Patch(color=BLEND_COLOUR, alpha=0.3, label="blended corners"))
    for kind in dict.fromkeys(kinds):
        marker, colour, text = SWITCH_STYLE.get(kind, ("X", "black", kind))
        handles.append(Line2D([], [], marker=marker, ms=9, mfc=colour, mec="black", ls="none",
                              label=text))
    ax.figure.legend(handles=handles, loc="lower left", bbox_to_anchor=(0.04, 0.005), ncol=4,
                     fontsize=9, frameon=False)


def _forward_starts(profile) -> list[tuple[int, float]]:
    """Where forward curves start: the start, and each point where the profile leaves the
    backward envelope (from there on it accelerates at U until it meets the envelope again)."""
    scale = float(np.max(profile.controllable, initial=0.0)) or 1.0
    on = profile.x >= profile.controllable - 1e-6 * scale
    leaving = np.flatnonzero(on[:-1] & ~on[1:])
    return [(0, float(profile.x[0]))] + [(int(i), float(profile.x[i])) for i in leaving
                                          if 0 < i < len(profile.s) - 2]


def _switch_label(point, rows: Rows, profile, limits: JointLimits) -> str:
    """The binding limit at a switch point; on the velocity-limit curve, the joint whose
    velocity limit it is."""
    if point.kind == "velocity_limit":
        i = int(np.argmin(np.abs(profile.s - point.s)))
        # rows of x alone: joint velocity limits and link speed limits
        velocity = np.flatnonzero(~rows.a.any(axis=0) & ~rows.d.any(axis=0))
        with np.errstate(divide="ignore"):
            caps = np.where(rows.b[i, velocity] > 0, rows.hi[i, velocity] / rows.b[i, velocity],
                            np.inf)
        return rows.labels[velocity[int(np.argmin(caps))]]
    label = point.limit
    for prefix in ("the ",):
        label = label.removeprefix(prefix)
    return label.removesuffix(" limits").removesuffix(" limit")


def _motion_cones(ax, rows: Rows, profile, top: float) -> None:
    """Wedges between the directions (sd, L) and (sd, U) at a few admissible points."""
    s = profile.s
    picks = np.linspace(0.1, 0.9, CONE_POSITIONS)
    index = np.searchsorted(s, picks).clip(0, len(s) - 1)
    ceiling = np.minimum(profile.mvc[index], top ** 2)
    for level in CONE_LEVELS:
        x = level ** 2 * ceiling  # sd at that fraction of the MVC (or of the plot's height)
        L, U = sdd_bounds(rows, index, x)
        for i, xi, lo, hi in zip(index, x, L, U):
            if not lo <= hi or xi <= 0:
                continue
            _cone(ax, s[i], np.sqrt(xi), lo, hi)


def _cone(ax, s0: float, sd0: float, lo: float, hi: float) -> None:
    to_px = ax.transData
    origin = to_px.transform((s0, sd0))
    angles = []
    for sdd in (lo, hi):
        tip = to_px.transform((s0 + sd0 * 1e-3, sd0 + sdd * 1e-3))  # direction (sd, sdd)
        step = tip - origin
        angles.append(np.arctan2(step[1], step[0]))
    arc = np.linspace(angles[0], angles[1], 16)
    edge = origin + CONE_LENGTH_PX * np.stack([np.cos(arc), np.sin(arc)], axis=1)
    corners = to_px.inverted().transform(np.vstack([origin, edge]))
    ax.add_patch(Polygon(corners, closed=True, fc=CONE_COLOUR, ec=CONE_COLOUR, alpha=0.45,
                         lw=1.0, zorder=8))
    ax.plot(s0, sd0, marker=".", color=CONE_COLOUR, ms=5, zorder=8)


# ----------------------------------------------------------------------------------------------
# Joint limits over time


def _limits_over_time(panels, result: RetimeResult, retimer: Retimer,
                      limits: JointLimits) -> None:
    duration = result.duration
    t = uniform_times(duration, duration / TIME_SAMPLES) if duration > 0 else np.zeros(1)
    trajectory = evaluate(result.path, result.profile, t)
    velocity = np.abs(trajectory.qd) / limits.velocity
    acceleration = limits.acceleration_ratio(trajectory.qd, trajectory.qdd)
    effort = None
    if retimer.dynamics is not None and np.isfinite(limits.effort).any():
        rigid = retimer.dynamics.rnea(trajectory.q, trajectory.qd, trajectory.qdd)
        tau = rigid + limits.friction(trajectory.qd, rigid)
        effort = limits.effort_ratio(tau, trajectory.qd)
    switch_times = np.interp([p.s for p in result.profile.switch_points], result.profile.s,
                             result.profile.t)
    # the links' speeds join the joint velocities, their acceleration the joint accelerations
    links, link_ratio = cartesian_ratios(limits.cartesian, trajectory.q, trajectory.qd,
                                         trajectory.qdd)
    speeds = [c for c, label in enumerate(links) if label.endswith(" speed")]
    accelerations = [c for c in range(len(links)) if c not in speeds]
    names = list(limits.names)
    specs = ((np.hstack([velocity, link_ratio[:, speeds]]), names + [links[c] for c in speeds],
              "velocity  |q̇| / max_velocity" + ("; link speeds" if speeds else "")),
             (np.hstack([acceleration, link_ratio[:, accelerations]]),
              names + [links[c] for c in accelerations],
              "acceleration  |q̈| / max_acceleration (or max_deceleration)"
              + ("; link |a|" if accelerations else "")),
             (effort, names, "effort  |τ + k q̇| / max_effort"))
    colours = [f"C{j % 10}" for j in range(limits.dof)]
    link_styles = {label: LINK_STYLES[c % len(LINK_STYLES)] for c, label in enumerate(links)}
    for ax, (ratio, labels, title) in zip(panels, specs):
        ax.set_title(title, fontsize=10.5, loc="left")
        ax.axhline(1.0, color="black", lw=1.2, ls="--", zorder=2)
        for when in switch_times:
            ax.axvline(when, color="0.7", lw=0.9, ls=":", zorder=0)
        ax.set_xlim(0, max(duration, 1e-9))
        ax.set_ylabel("ratio to limit", fontsize=9.5)
        ax.grid(True, alpha=0.25)
        if ratio is None:
            ax.set_ylim(0, 1.15)
            ax.text(0.5, 0.5, "no effort limits (use_dynamics false or no max_effort)",
                    transform=ax.transAxes, ha="center", va="center", fontsize=10)
            continue
        ratio = np.where(np.isfinite(ratio), ratio, np.nan)
        worst = np.nanmax(ratio, axis=0, initial=0.0)
        for j in range(ratio.shape[1]):
            binding = worst[j] >= BINDING_RATIO
            colour, style = ((colours[j], "-") if j < limits.dof
                             else (CARTESIAN_COLOUR, link_styles[labels[j]]))
            ax.plot(t, ratio[:, j], color=colour, ls=style, lw=1.9 if binding else 0.9,
                    alpha=1.0 if binding else 0.75, zorder=4 if binding else 3)
        ax.set_ylim(0, 1.15)
        j = int(np.argmax(worst))
        k = int(np.nanargmax(ratio[:, j]))
        ax.plot(t[k], ratio[k, j], marker="o", ms=7, mfc="none", mec="black", mew=1.5, zorder=6)
        state = "binding" if worst[j] >= BINDING_RATIO else "highest"
        ax.text(0.995, 0.04, f"{state}: {labels[j]} {worst[j]:.3f} at t={t[k]:.2f} s",
                transform=ax.transAxes, ha="right", va="bottom", fontsize=9,
                bbox=dict(boxstyle="round,pad=0.25", fc="white", ec="0.6", alpha=0.9), zorder=7)
    for ax in panels[:-1]:
        ax.tick_params(labelbottom=False)
    panels[-1].set_xlabel("time t (s)", fontsize=11)
    handles = [Line2D([], [], color=colours[j], lw=1.9, label=name)
               for j, name in enumerate(limits.names)]
    handles += [Line2D([], [], color=CARTESIAN_COLOUR, ls=style, lw=1.9,
                       label=label.replace(" ", "\n"))  # the legend is narrow
                for label, style in link_styles.items()]
    handles += [Line2D([], [], color="black", lw=1.2, ls="--", label="limit (ratio 1)"),
                Line2D([], [], color="0.7", lw=0.9, ls=":", label="switch point times"),
                Line2D([], [], marker="o", mfc="none", mec="black", ls="none",
                       label="highest ratio")]
    panels[0].legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                     fontsize=9, frameon=False, title="joints (thick: reach the limit)",
                     title_fontsize=9)
