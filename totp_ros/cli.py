"""Command-line tools, without a ROS graph: `totp_retime` (path files to timed trajectories) and
`totp_plot` (one path file to its phase-plane picture).

Path file formats (joint names in any order; each is mapped to the retimer's joint order, and
every retimed joint must appear exactly once):

YAML (.yaml, .yml)::

    joint_names: [panda_joint1, panda_joint2, ...]
    points:
      - [0.0, -0.5, ...]      # one waypoint: one position (rad or m) per name
      - [0.8, 0.2, ...]

CSV (.csv): a header row of joint names, then one waypoint per row. Blank lines and lines
starting with '#' are skipped.

Exit status: 0 success, 1 a path file, params file or retiming failed (one line on stderr
naming the file, and the line or key), 2 bad options (argparse).
"""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import yaml

from .compile_ahead import warm_up
from .core.check import check_trajectory
from .config import NODE_NAME, SPECS, Settings, build_retimer, check_value, \
    load_params_file, robot_xml, settings_from_parameters
from .core.errors import RetimingError
from .joint_order import column_order
from .core.retimer import RetimeResult, Retimer

YAML_SUFFIXES = (".yaml", ".yml")
CSV_SUFFIXES = (".csv",)
OUTPUT_SUFFIX = ".timed"  # <stem>.timed.yaml, <stem>.timed.csv


class PathFileError(RetimingError):
    """A path file that cannot be read; the message names the file, and the line or key."""


# ----------------------------------------------------------------------------------------------
# Path files


def read_path_file(path: str | os.PathLike, joint_names: Sequence[str]) -> np.ndarray:
    """Waypoints (N, n) of a YAML or CSV path file, columns in `joint_names` order.

    Raises PathFileError naming the file, and the line or key.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as error:
        raise PathFileError(f"{path}: cannot read the path file: {error}") from None
    suffix = path.suffix.lower()
    if suffix in YAML_SUFFIXES:
        names, points = _read_yaml(text, path)
    elif suffix in CSV_SUFFIXES:
        names, points = _read_csv(text, path)
    else:
        raise PathFileError(f"{path}: unknown path file type {suffix or '(none)'!r}: name it "
                            f"*.yaml, *.yml or *.csv")
    return points[:, _column_order(names, joint_names, path)]


def _column_order(names: list[str], joint_names: Sequence[str], path: Path) -> list[int]:
    """Index into the file's columns for each retimed joint, in the retimer's order."""
    try:
        return column_order(names, joint_names)
    except RetimingError as error:
        raise PathFileError(f"{path}: joint_names: {error}") from None


def _read_yaml(text: str, path: Path) -> tuple[list[str], np.ndarray]:
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        document = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(error, "problem", None) or str(error)
        raise PathFileError(f"{path}: {where}not valid YAML: {problem}") from None
    finally:
        loader.dispose()
    if not isinstance(document, dict):
        raise PathFileError(f"{path}: expected a mapping with keys joint_names and points")
    lines = {key.value: value for key, value in node.value}  # key -> its value's node
    for key in document:
        if key not in ("joint_names", "points"):
            raise PathFileError(f"{path}: line {_line(lines.get(key))}: unknown key {key!r} "
                                "(expected joint_names and points)")
    for key in ("joint_names", "points"):
        if key not in document:
            raise PathFileError(f"{path}: missing key {key} (expected joint_names and points)")
    names = document["joint_names"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise PathFileError(f"{path}: line {_line(lines['joint_names'])}: joint_names must be "
                            "a non-empty list of joint names")
    points = document["points"]
    if not isinstance(points, list):
        raise PathFileError(f"{path}: line {_line(lines['points'])}: points must be a list of "
                            "waypoints, one list of positions each")
    rows = []
    for k, (point, point_node) in enumerate(zip(points, lines["points"].value)):
        line = _line(point_node)
        if not isinstance(point, list):
            raise PathFileError(f"{path}: line {line}: points[{k}] must be a list of "
                                f"{len(names)} positions")
        if len(point) != len(names):
            raise PathFileError(f"{path}: line {line}: points[{k}] has {len(point)} values, "
                                f"expected {len(names)} (one per joint name)")
        for j, value in enumerate(point):
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise PathFileError(
                    f"{path}: line {_line(point_node.value[j])}: points[{k}], joint "
                    f"{names[j]}: {value!r} is not a finite number")
        rows.append([float(v) for v in point])
    return names, np.array(rows, dtype=float).reshape(len(rows), len(names))


def _line(node) -> str:
    return "?" if node is None else str(node.start_mark.line + 1)


def _read_csv(text: str, path: Path) -> tuple[list[str], np.ndarray]:
    reader = csv.reader(io.StringIO(text))
    names: list[str] | None = None
    rows = []
    try:
        for fields in reader:
            line = reader.line_num
            if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
                continue
            fields = [f.strip() for f in fields]
            if names is None:
                if not all(fields):
                    raise PathFileError(f"{path}: line {line}: the header row needs a joint "
                                        "name in every column")
                names = fields
                continue
            if len(fields) != len(names):
                raise PathFileError(f"{path}: line {line}: {len(fields)} values, expected "
                                    f"{len(names)} (one per joint in the header)")
            row = []
            for name, field in zip(names, fields):
                try:
                    value = float(field)
                except ValueError:
                    value = math.nan
                if not math.isfinite(value):
                    raise PathFileError(f"{path}: line {line}, joint {name}: {field!r} is not a "
                                        "finite number")
                row.append(value)
            rows.append(row)
    except csv.Error as error:
        raise PathFileError(f"{path}: line {reader.line_num}: not valid CSV: {error}") from None
    if names is None:
        raise PathFileError(f"{path}: empty: expected a header row of joint names, then one "
                            "waypoint per row")
    return names, np.array(rows, dtype=float).reshape(len(rows), len(names))


# ----------------------------------------------------------------------------------------------
# Timed trajectories


def _number(value: float) -> str:
    """repr of a float that YAML 1.1 (PyYAML) reads back as the same float."""
    text = repr(float(value))
    if "e" in text and "." not in text:
        mantissa, exponent = text.split("e")
        text = f"{mantissa}.0e{exponent}"
    return text


def _row(values) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


def trajectory_yaml(result: RetimeResult, names: Sequence[str], source: str,
                    binding: Sequence[str]) -> str:
    """A timed trajectory as YAML, laid out like trajectory_msgs/JointTrajectory.

    `duration` is the last point's time_from_start (RetimeResult.duration).
    """
    tr = result.trajectory
    lines = [f"# timed by totp_retime from {source}",
             f"joint_names: [{', '.join(names)}]",
             f"duration: {_number(tr.t[-1])}  # s, time_from_start of the last point",
             f"solve_time: {_number(result.solve_time)}  # s",
             f"binding_limits: [{', '.join(binding)}]",
             "points:  # time_from_start s; positions rad (m), velocities rad/s, "
             "accelerations rad/s^2, effort N*m (N)"]
    for k in range(len(tr.t)):
        lines.append(f"  - time_from_start: {_number(tr.t[k])}")
        lines.append(f"    positions: {_row(tr.q[k])}")
        lines.append(f"    velocities: {_row(tr.qd[k])}")
        lines.append(f"    accelerations: {_row(tr.qdd[k])}")
        if tr.effort is not None:
            lines.append(f"    effort: {_row(tr.effort[k])}")
    return "\n".join(lines) + "\n"


def trajectory_csv(result: RetimeResult, names: Sequence[str]) -> str:
    """A timed trajectory as CSV: time, then positions, velocities, accelerations, efforts."""
    tr = result.trajectory
    blocks = [("position", tr.q), ("velocity", tr.qd), ("acceleration", tr.qdd)]
    if tr.effort is not None:
        blocks.append(("effort", tr.effort))
    header = ["time"] + [f"{name}/{kind}" for kind, _ in blocks for name in names]
    table = np.hstack([tr.t[:, None]] + [values for _, values in blocks])
    out = io.StringIO()
    out.write(",".join(header) + "\n")
    for row in table:
        out.write(",".join(repr(float(v)) for v in row) + "\n")
    return out.getvalue()


# ----------------------------------------------------------------------------------------------
# Shared options


def _parameter_type(name: str):
    """argparse type for a parameter of config.PARAMETERS, checked against its range."""
    def convert(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        problem = check_value(name, value)
        if problem:
            raise argparse.ArgumentTypeError(problem.replace(name, "the value", 1))
        return value
    convert.__name__ = name  # argparse names the type in its messages
    return convert


def _add_common_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "-p", "--params", required=True, metavar="FILE",
        help="ROS 2 params file of the retimer (robot, joints, limits), e.g. config/panda.yaml; "
             "the same file the node takes with --ros-args --params-file")
    parser.add_argument(
        "--node-name", default=NODE_NAME, metavar="NAME",
        help=f"the node section to read from the params file (default: {NODE_NAME}; a /** "
             "section is read too)")
    for option, name, what in (
            ("--velocity-scaling", "velocity_scaling_factor", "every velocity limit"),
            ("--acceleration-scaling", "acceleration_scaling_factor",
             "every acceleration and deceleration limit"),
            ("--effort-scaling", "effort_scaling_factor", "every effort limit"),
            ("--jerk-scaling", "jerk_scaling_factor", "every jerk limit")):
        parser.add_argument(
            option, type=_parameter_type(name), metavar="F",
            help=f"factor in (0, 1] on {what} (default: {name} of the params file, else 1)")
    parser.add_argument(
        "--path-interpolation", choices=SPECS["path_interpolation"].choices,
        help="blend: straight segments between the waypoints, corners cut within "
             "--max-deviation; spline: the C2 spline through every waypoint (default: "
             "path_interpolation of the params file, else blend)")
    parser.add_argument(
        "--max-deviation", type=_parameter_type("max_deviation"), metavar="RAD",
        help="how far (rad, joint space) a blended corner may leave the polyline through the "
             "waypoints; dense waypoints within half of it of a straight segment are thinned "
             "into it (default: max_deviation of the params file, else 0.1)")


def _load(args) -> tuple[Settings, Retimer]:
    flat = load_params_file(args.params, args.node_name)
    settings = settings_from_parameters(flat)
    urdf = robot_xml(settings)
    if urdf is None:
        raise RetimingError(f"{args.params}: neither robot_description nor "
                            "robot_description_file is set: the tools need the robot model")
    retimer = build_retimer(settings, urdf)
    warm_up(retimer)  # the solve times reported are then those of a warm process
    return settings, retimer


def _scaling(args, settings: Settings) -> dict[str, float]:
    """The retime call's scaling keywords (in JointLimits.scaled's order): options, else the
    params file."""
    pick = lambda given, default: default if given is None else given  # noqa: E731
    return dict(velocity_scaling=pick(args.velocity_scaling, settings.velocity_scaling_factor),
                acceleration_scaling=pick(args.acceleration_scaling,
                                          settings.acceleration_scaling_factor),
                effort_scaling=pick(args.effort_scaling, settings.effort_scaling_factor),
                jerk_scaling=pick(args.jerk_scaling, settings.jerk_scaling_factor))


def _path_shape(args, settings: Settings) -> dict:
    """The retime call's path_interpolation and max_deviation: options, else the params file."""
    return dict(path_interpolation=args.path_interpolation or settings.path_interpolation,
                max_deviation=args.max_deviation or settings.max_deviation)


def _fail(prog: str, message: str) -> int:
    print(f"{prog}: error: {message}", file=sys.stderr)
    return 1


# ----------------------------------------------------------------------------------------------
# totp_retime


def retime_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="totp_retime",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Retime joint paths time-optimally, offline (no ROS graph), under the\n"
                    "limits of a params file, and write each timed trajectory as YAML and/or CSV.",
        epilog="""path files (joint names in any order; every retimed joint exactly once):
  YAML  joint_names: [j1, j2, ...]
        points: [[0.0, 0.1, ...], [0.5, -0.2, ...], ...]   # one position list per waypoint
  CSV   a header row of joint names, then one waypoint per row ('#' lines are skipped)

outputs, for a path file NAME.yaml or NAME.csv, in --output-dir:
  NAME.timed.yaml  joint_names, duration (s), solve_time (s), binding_limits, and points with
                   time_from_start, positions, velocities, accelerations, effort (not with
                   --no-effort)
  NAME.timed.csv   columns time, then <joint>/position, <joint>/velocity,
                   <joint>/acceleration, <joint>/effort; one row per sample
stdout gets one line per retimed file: its duration, points and outputs.

exit status: 0 all retimed; 1 a file, the params file or a retiming failed (each failure is
one line on stderr naming the file, and the line or key; the other files are still done);
2 bad options.

example:
  totp_retime -p config/panda.yaml -o out/ paths/*.yaml --velocity-scaling 0.5""")
    parser.add_argument("paths", nargs="+", metavar="PATH_FILE",
                        help="path files to retime (.yaml, .yml or .csv)")
    _add_common_options(parser)
    parser.add_argument(
        "-o", "--output-dir", metavar="DIR", type=Path,
        help="folder for the timed trajectories, made if missing (default: beside each path "
             "file)")
    parser.add_argument(
        "-f", "--format", choices=("yaml", "csv", "both"), default="both",
        help="what to write for each path file (default: both)")
    parser.add_argument(
        "--sample-period", type=_parameter_type("sample_period"), metavar="SECONDS",
        help="output sample period in s; 0: a sample at every input waypoint (either way "
             "with the samples joint_trajectory_controller's interpolation needs in between; "
             "default: sample_period of the params file, else 0.01)")
    parser.add_argument(
        "--no-effort", action="store_true",
        help="leave the predicted efforts out (joint_trajectory_controller refuses a "
             "trajectory with efforts unless it commands effort)")
    parser.add_argument(
        "-q", "--quiet", action="store_true",
        help="no progress line on stderr (it is shown when more than one file is given)")
    return parser


def retime_main(argv: Sequence[str] | None = None) -> int:
    parser = retime_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    outputs = [_outputs(Path(p), args.output_dir, args.format) for p in args.paths]
    clash = _first_clash(args.paths, outputs)
    if clash:
        parser.error(clash)
    try:
        settings, retimer = _load(args)
    except RetimingError as error:
        return _fail(prog, str(error))
    scaling = _scaling(args, settings)
    period = settings.sample_period if args.sample_period is None else args.sample_period
    limits = retimer.limits.scaled(*scaling.values())
    progress = _Progress(len(args.paths), enabled=len(args.paths) > 1 and not args.quiet)
    failures = 0
    for k, (name, targets) in enumerate(zip(args.paths, outputs)):
        progress.update(k, name)
        try:
            waypoints = read_path_file(name, limits.names)
            try:
                result = retimer.retime(waypoints, sample_period=period,
                                        efforts=not args.no_effort, **scaling,
                                        **_path_shape(args, settings))
            except RetimingError as error:
                raise RetimingError(f"{name}: {error}") from None
            tr = result.trajectory
            report = check_trajectory(tr.t, tr.q, tr.qd, tr.qdd, limits, retimer.dynamics)
            for target in targets:
                target.parent.mkdir(parents=True, exist_ok=True)
                text = trajectory_yaml(result, limits.names, name, report.binding()) \
                    if target.suffix == ".yaml" else trajectory_csv(result, limits.names)
                target.write_text(text)
        except (RetimingError, OSError) as error:
            failures += 1
            progress.clear()
            _fail(prog, str(error))
            continue
        progress.clear()
        print(f"{name}: duration {tr.t[-1]:.6f} s, {len(tr.t)} points, solve "
              f"{result.solve_time * 1e3:.0f} ms -> {', '.join(str(t) for t in targets)}",
              flush=True)
    progress.done(len(args.paths) - failures, failures)
    return 1 if failures else 0


def _outputs(path: Path, output_dir: Path | None, fmt: str) -> list[Path]:
    folder = path.parent if output_dir is None else output_dir
    suffixes = {"yaml": [".yaml"], "csv": [".csv"], "both": [".yaml", ".csv"]}[fmt]
    return [folder / f"{path.stem}{OUTPUT_SUFFIX}{suffix}" for suffix in suffixes]


def _first_clash(paths: Sequence[str], outputs: list[list[Path]]) -> str | None:
    """Two path files that would write the same output file (same stem, same folder)."""
    seen: dict[Path, str] = {}
    for name, targets in zip(paths, outputs):
        for target in targets:
            key = target.resolve()
            if key in seen and seen[key] != name:
                return (f"{seen[key]} and {name} would both write {target}: rename one, or "
                        "retime them into different --output-dir folders")
            seen[key] = name
    return None


class _Progress:
    """One progress line on stderr: redrawn in place on a terminal, a line per file elsewhere."""

    WIDTH = 30

    def __init__(self, total: int, enabled: bool):
        self.total, self.enabled = total, enabled
        self.tty = enabled and sys.stderr.isatty()
        self.started = time.perf_counter()
        self.shown = False

    def update(self, k: int, name: str) -> None:
        if not self.enabled:
            return
        filled = self.WIDTH * k // self.total
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        text = f"[{bar}] {k}/{self.total} retiming {name}"
        if self.tty:
            sys.stderr.write("\r\033[K" + text)
            self.shown = True
        else:
            sys.stderr.write(text + "\n")
        sys.stderr.flush()

    def clear(self) -> None:
        if self.tty and self.shown:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
            self.shown = False

    def done(self, ok: int, failed: int) -> None:
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.started
        bar = "#" * self.WIDTH
        sys.stderr.write(f"[{bar}] {self.total}/{self.total} done in {elapsed:.1f} s: {ok} "
                         f"retimed, {failed} failed\n")
        sys.stderr.flush()


# ----------------------------------------------------------------------------------------------
# totp_plot


def plot_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="totp_plot",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Retime one joint path under the limits of a params file and draw, as a "
                    "PNG, its\nphase plane (maximum velocity curve, integral curves, switch "
                    "points, motion cones,\nthe profile) beside its joint velocity, "
                    "acceleration and effort ratios to the limits\nover time.",
        epilog="""the path file is YAML (joint_names: [...], points: [[...], ...]) or CSV (a
header row of joint names, one waypoint per row); see totp_retime --help.

exit status: 0 written; 1 the path file, the params file or the retiming failed (one line on
stderr naming the file, and the line or key); 2 bad options.

example:
  totp_plot -p config/panda.yaml paths/pick.yaml -o pick.png""")
    parser.add_argument("path", metavar="PATH_FILE", help="the path file (.yaml, .yml, .csv)")
    _add_common_options(parser)
    parser.add_argument(
        "-o", "--output", metavar="PNG", type=Path,
        help="the picture to write (default: PATH_FILE's name with .png, in the current "
             "folder)")
    parser.add_argument(
        "--robot-name", metavar="NAME",
        help="robot name for the title (default: the name in the URDF)")
    parser.add_argument(
        "--dpi", type=_positive_int, default=100,
        help="resolution; the picture is 15 x 8 inches (default: 100, i.e. 1500 x 800 pixels)")
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if not 20 <= value <= 600:
        raise argparse.ArgumentTypeError(f"must be within 20 and 600, got {value}")
    return value


def plot_main(argv: Sequence[str] | None = None) -> int:
    parser = plot_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    output = args.output or Path(Path(args.path).stem + ".png")
    if output.suffix.lower() != ".png":
        parser.error(f"--output must name a .png file, got {output}")
    try:
        settings, retimer = _load(args)
        scaling = _scaling(args, settings)
        limits = retimer.limits.scaled(*scaling.values())
        waypoints = read_path_file(args.path, limits.names)
        try:
            result = retimer.retime(waypoints, sample_period=settings.sample_period, **scaling,
                                    **_path_shape(args, settings))
        except RetimingError as error:
            raise RetimingError(f"{args.path}: {error}") from None
        from .plot import plot_result  # matplotlib only for this command
        robot = args.robot_name or (retimer.dynamics.model.name if retimer.dynamics is not None
                                    else "") or Path(args.params).stem
        written = plot_result(result, retimer, output, robot, limits=limits, dpi=args.dpi)
    except (RetimingError, OSError) as error:
        return _fail(prog, str(error))
    print(f"{args.path}: duration {result.duration:.6f} s, solve {result.solve_time * 1e3:.0f} "
          f"ms -> {written}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(retime_main())
