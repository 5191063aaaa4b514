"""The `exosim` command's options: one parser, a function per command.

exosim.app.cli runs the commands it parses. The parser imports only the choices it
offers (small modules of their own), so that `exosim --help` and every command start
without the libraries the other commands use.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from exosim.comparison.support_mode import SupportMode
from exosim.dynamics.criterion import Criterion
from exosim.exo.search import Search
from exosim.mocap.up_axis import UpAxis

__all__ = [
    "DEFAULT_DESIGN_DEVICE_DIR",
    "DEFAULT_DESIGN_PROFILE_DIR",
    "DEFAULT_DESIGN_SETTING_DIR",
    "DEFAULT_IK_DIR",
    "DEFAULT_PROFILE_DIR",
    "build_parser",
]

DEFAULT_PROFILE_DIR = Path("results") / "profile"
DEFAULT_IK_DIR = Path("results") / "ik"
DEFAULT_DESIGN_DEVICE_DIR = Path("results") / "design" / "device"
DEFAULT_DESIGN_SETTING_DIR = Path("results") / "design" / "setting"
DEFAULT_DESIGN_PROFILE_DIR = Path("results") / "design" / "profile"

Commands = argparse._SubParsersAction
"""What add_subparsers returns; each command adds its parser to it."""


def _mm_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a comma-separated list of numbers (e.g. 20,35,50)"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("give at least one value")
    return values


def build_parser() -> argparse.ArgumentParser:
    """The parser of the whole command line."""
    parser = argparse.ArgumentParser(
        prog="exosim", description="Open human–exoskeleton musculoskeletal simulation."
    )
    commands = parser.add_subparsers(dest="command", required=True)
    _profile_command(commands)
    _calibrate_command(commands)
    _model_command(commands)
    _device_command(commands)
    _trial_command(commands)
    _view_command(commands)
    _batch_command(commands)
    _demo_command(commands)
    _synthesize_command(commands)
    _ik_command(commands)
    _design_command(commands)
    return parser


def _profile_command(commands: Commands) -> None:
    """`exosim profile`: the support profile over shoulder angle."""
    profile = commands.add_parser(
        "profile", help="support force and torque of the Skelex 360 over shoulder angle"
    )
    profile.add_argument(
        "--bc-mm",
        type=_mm_list,
        default=[20, 30, 40, 50],
        help="cable arm B_c values [mm] (default 20,30,40,50)",
    )
    profile.add_argument(
        "--ba-mm",
        type=_mm_list,
        default=[160, 200],
        help="support arm B_a values [mm] (default 160,200)",
    )
    profile.add_argument("--from-deg", type=float, default=20.0, help="first angle [deg]")
    profile.add_argument("--to-deg", type=float, default=200.0, help="last angle [deg]")
    profile.add_argument("--step-deg", type=float, default=1.0, help="angle step [deg]")
    profile.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_PROFILE_DIR,
        help=f"output directory (default {DEFAULT_PROFILE_DIR})",
    )
    profile.add_argument(
        "--json", action="store_true", help="print a JSON summary per setting instead of a table"
    )
    _calibration_argument(profile)


def _calibrate_command(commands: Commands) -> None:
    """`exosim calibrate`: the fit of the unpublished device parameters."""
    calibrate = commands.add_parser(
        "calibrate", help="fit the unpublished device parameters to the paper's targets"
    )
    calibrate.add_argument(
        "--write", action="store_true", help="rewrite models/skelex/calibrated.toml with the result"
    )
    calibrate.add_argument(
        "--search",
        choices=[s.value for s in Search],
        default=Search.LOCAL.value,
        help="local: Nelder–Mead from the documented start (minutes); global: seeded "
        "differential evolution first (tens of minutes)",
    )
    calibrate.add_argument(
        "--workers", type=int, default=1, help="processes for the global search (default 1)"
    )
    calibrate.add_argument(
        "--evaluations",
        type=int,
        default=600,
        help="objective evaluations for Nelder–Mead (default 600)",
    )
    calibrate.add_argument(
        "--inclined",
        action="store_true",
        help="fit the shoulder axis's inclination (0-25°) and direction too; --write then "
        "writes models/skelex/calibrated_inclined.toml, leaving calibrated.toml as it is",
    )
    calibrate.add_argument(
        "--reach",
        type=int,
        default=0,
        metavar="N",
        help="instead of fitting, map what the mechanism reaches over the plausible box "
        "(N samples, inclined and planar) into --out",
    )
    calibrate.add_argument(
        "--out",
        type=Path,
        default=None,
        help="also write the fitted device's support_force.png and beam_shapes.png "
        "(Figures 6 and A1), or the --reach map, here (default for --reach: "
        "results/calibration)",
    )


def _model_command(commands: Commands) -> None:
    """`exosim model` and its subcommands: report, export, fit-paths."""
    model = commands.add_parser("model", help="the human model")
    model_commands = model.add_subparsers(dest="model_command", required=True)
    report = model_commands.add_parser(
        "report", help="deltoid moment arms, segment masses and joint ranges of the human model"
    )
    _subject_arguments(report)
    report.add_argument("--json", action="store_true", help="print the report as JSON")
    report.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="the MoBL-ARMS reference folder to compare the muscle paths with (default: "
        "shared/reference/mobl-arms beside the checkout; skipped when that is absent)",
    )
    report.add_argument(
        "--figures",
        type=Path,
        default=None,
        help="write the deltoid moment-arm figures (exosim beside OpenSim) to this folder",
    )
    report.add_argument(
        "--max-plane-deg",
        type=float,
        default=None,
        help="compare the paths on the grid's poses up to this plane of elevation only "
        "(e.g. 90, where overhead work is done; default: the whole grid, 0-120 deg)",
    )
    export = model_commands.add_parser(
        "export", help="write the scaled human model as MJCF, with its meshes beside it"
    )
    _subject_arguments(export)
    export.add_argument("out", type=Path, help="the MJCF file to write (e.g. human.xml)")
    export.add_argument(
        "--device", choices=("skelex",), default=None, help="write the human wearing the device"
    )
    export.add_argument("--bc-mm", type=float, default=35.0, help="cable arm B_c [mm]")
    export.add_argument("--ba-mm", type=float, default=160.0, help="support arm B_a [mm]")
    export.add_argument(
        "--support-mode", choices=("profile", "mechanism"), default="profile", help="device mode"
    )
    fit_paths = model_commands.add_parser(
        "fit-paths",
        help="fit the muscle paths to MoBL-ARMS's lengths and moment arms (a few minutes each)",
    )
    fit_paths.add_argument(
        "--reference",
        type=Path,
        default=None,
        help="the MoBL-ARMS reference folder (default: shared/reference/mobl-arms beside the "
        "checkout)",
    )
    fit_paths.add_argument(
        "--muscles",
        type=lambda text: tuple(text.split(",")),
        default=None,
        help="comma-separated muscles to fit (default: all 22 the reference holds)",
    )
    fit_paths.add_argument(
        "--write",
        action="store_true",
        help="write the fitted paths into models/human/muscle_paths.toml (the others kept)",
    )
    fit_paths.add_argument(
        "--jobs", type=int, default=1, help="muscles fitted at once, one process each"
    )
    fit_paths.add_argument(
        "--turned-sides",
        action="store_true",
        help="also start from MoBL-ARMS's path with each wrap's side site turned to six sides "
        "(the table was fitted without)",
    )
    fit_paths.add_argument(
        "--restarts",
        type=int,
        default=0,
        help="random restarts per muscle around its two best screened starts (about 5 s each)",
    )
    fit_paths.add_argument(
        "--seed", type=int, default=0, help="the restarts' random seed (with the muscle's)"
    )


def _device_command(commands: Commands) -> None:
    """`exosim device` and its subcommand check."""
    device = commands.add_parser("device", help="the device model in MJCF")
    device_commands = device.add_subparsers(dest="device_command", required=True)
    check = device_commands.add_parser(
        "check", help="chain, single revolute joint, mechanism and energy checks per setting"
    )
    check.add_argument("--bc-mm", type=_mm_list, default=[20.0, 50.0], help="B_c values [mm]")
    check.add_argument("--ba-mm", type=_mm_list, default=[160.0, 200.0], help="B_a values [mm]")
    check.add_argument("--links", type=int, default=10, help="hinged links per back frame")
    check.add_argument("--figure", type=Path, default=None, help="write Figure A1 (PNG) here")
    check.add_argument(
        "--human", action="store_true", help="also check the device worn in pure flexion (slow)"
    )
    check.add_argument("--json", action="store_true", help="print JSON")
    _calibration_argument(check)


def _design_profile_command(design_commands: Commands) -> None:
    """`exosim design profile`: the support profile that minimises an objective."""
    profile = design_commands.add_parser(
        "profile", help="the support profile T(θ) that minimises an objective over trials"
    )
    profile.add_argument(
        "trials", type=Path, nargs="+", help="trials to optimise on (as exosim trial takes them)"
    )
    profile.add_argument(
        "--holdout",
        type=Path,
        nargs="+",
        default=[],
        metavar="TRIAL",
        help="trials the optimum is reported on, not optimised on",
    )
    profile.add_argument(
        "--objective",
        default="deltoid",
        help="deltoid (default), gh_mean, gh_peak, effort, opposition, or name=weight,...",
    )
    profile.add_argument(
        "--form",
        default="spline",
        help="spline (default: a cubic B-spline over 20-200°) or gauss5 (the five-term Gaussian)",
    )
    profile.add_argument(
        "--knots", type=int, default=10, help="the spline's coefficients (default 10)"
    )
    profile.add_argument(
        "--uncovered",
        default=None,
        help="outside the trials' elevations: best-setting (the spline's default: the "
        "coefficients there held at the best device setting's) or free (gauss5's)",
    )
    profile.add_argument(
        "--peak-Nm",
        type=float,
        default=None,
        help="largest support torque [N·m] (default: the largest peak of the device's settings)",
    )
    profile.add_argument(
        "--max-slope-Nm-per-deg",
        type=float,
        default=None,
        help="steepest |dT/dθ| [N·m/deg] (default: the steepest of the device's settings)",
    )
    profile.add_argument(
        "--starts", type=int, default=2, help="seeded random starts beside the settings' (2)"
    )
    profile.add_argument("--seed", type=int, default=0, help="the random starts' seed (0)")
    profile.add_argument(
        "--iterations", type=int, default=20, help="SLSQP iterations per start (default 20)"
    )
    profile.add_argument(
        "--criterion",
        choices=[c.value for c in Criterion if c is not Criterion.MINMAX],
        default="poly3",
        help="static optimisation's cost (default poly3)",
    )
    profile.add_argument(
        "--no-stability", action="store_true", help="drop the glenohumeral stability constraint"
    )
    _calibration_argument(profile)
    profile.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_DESIGN_PROFILE_DIR,
        help=f"output folder (default {DEFAULT_DESIGN_PROFILE_DIR}); a rerun resumes its log",
    )
    profile.add_argument(
        "--quiet", action="store_true", help="no progress bar (none off a terminal either)"
    )
    _starts_executor_arguments(profile)


def _trial_command(commands: Commands) -> None:
    """`exosim trial`: Free against Exo for a trial."""
    trial = commands.add_parser(
        "trial", help="Free against Exo for a trial: muscles and glenohumeral forces"
    )
    trial.add_argument(
        "trial", type=Path, help="a C3D, TRC or MCAP file, or a .mot or .sto of joint angles"
    )
    trial.add_argument("--bc-mm", type=float, default=35.0, help="cable arm B_c [mm] (default 35)")
    trial.add_argument(
        "--ba-mm", type=float, default=160.0, help="support arm B_a [mm] (default 160)"
    )
    _criterion_argument(trial)
    trial.add_argument(
        "--support-mode",
        choices=[m.value for m in SupportMode],
        default="profile",
        help="profile (default, the study's: T(θ) at the worn device's shoulder hinge), "
        "mechanism (cable and frame), ideal (T(θ) about the shoulder elevation)",
    )
    trial.add_argument(
        "--support-profile",
        type=Path,
        default=None,
        help="T(θ) as gauss5.json (ideal mode; default: the device model's fit at the setting)",
    )
    _window_argument(trial)
    trial.add_argument(
        "--no-stability", action="store_true", help="drop the glenohumeral stability constraint"
    )
    trial.add_argument(
        "--passive-forces",
        action="store_true",
        help="let the muscles' passive forces act on the joints (off by default, as OpenSim "
        "documents its static optimisation)",
    )
    trial.add_argument(
        "--body",
        choices=("subject", "mobl-arms"),
        default="subject",
        help="the subject's body, scaled from height and mass (default), or MoBL-ARMS's own "
        "size and segment inertia, for comparisons with OpenSim on MoBL-ARMS (joint-angle "
        "trials, ideal support)",
    )
    trial.add_argument(
        "--markerset",
        default=None,
        help="marker set name or .toml file (default: found from the file's labels)",
    )
    trial.add_argument("--subject", default=None, help="the subject in a multi-subject file")
    trial.add_argument("--static", type=Path, default=None, help="a static trial to scale on")
    _up_axis_argument(trial)
    _calibration_argument(trial)
    trial.add_argument(
        "--no-register", action="store_true", help="keep the marker set's marker positions"
    )
    trial.add_argument(
        "--emg",
        action="append",
        default=[],
        metavar="CHANNEL=MUSCLE",
        help="compare an EMG channel with a muscle's activation (repeatable)",
    )
    _subject_arguments(trial)
    trial.add_argument(
        "--out", type=Path, default=None, help="output folder (default results/<trial>)"
    )
    trial.add_argument(
        "--rerun", type=Path, default=None, metavar="FILE.rrd", help="write a rerun recording"
    )
    trial.add_argument(
        "--rerun-every", type=int, default=None, help="3D frames: every Nth (default: 25 Hz)"
    )
    trial.add_argument(
        "--mcap",
        type=Path,
        default=None,
        metavar="FILE.mcap",
        help="write the analysed trial for Foxglove (skeleton, muscles, forces, device, plots)",
    )
    trial.add_argument(
        "--mcap-every", type=int, default=None, help="its 3D frames: every Nth (default: 25 Hz)"
    )
    trial.add_argument(
        "--opensim",
        action="store_true",
        help="also write OpenSim's files: StaticOptimization's activations and forces, "
        "JointReaction's glenohumeral force, the joint angles as .mot (MoBL-ARMS's names)",
    )
    trial.add_argument(
        "--quiet", action="store_true", help="no progress bar (none off a terminal either)"
    )
    _workers_argument(trial, runs=True)


def _view_command(commands: Commands) -> None:
    """`exosim view`: open a recording."""
    view = commands.add_parser("view", help="open a rerun recording (.rrd)")
    view.add_argument("path", type=Path, help="the recording")


def _batch_command(commands: Commands) -> None:
    """`exosim batch`: a TOML config's trials and settings."""
    batch = commands.add_parser(
        "batch", help="every (trial, device setting) of a TOML config, in parallel; reruns resume"
    )
    batch.add_argument("config", type=Path, help="the batch's TOML file")
    _executor_arguments(batch)
    batch.add_argument(
        "--out", type=Path, default=None, help="output folder (default results/batch/<name>)"
    )
    batch.add_argument(
        "--quiet",
        action="store_true",
        help="a log line per finished task instead of the bar (so too off a terminal)",
    )


def _executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a batch's tasks run: --executor, --scheduler, --workers."""
    _cluster_arguments(parser, local="a process pool")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (one per core)")


def _cluster_arguments(parser: argparse.ArgumentParser, *, local: str) -> None:
    """--executor (`local` says what the local one is) and --scheduler."""
    parser.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help=f"local: {local} (default); dask: a Dask cluster",
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://host:8786); without it --executor dask starts a LocalCluster",
    )


def _starts_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """Where a design's starts run: --workers, --executor, --scheduler."""
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="processes the starts run on at once, or the size of a LocalCluster started for "
        "them (default: every core)",
    )
    _cluster_arguments(parser, local="forked processes")


def _design_command(commands: Commands) -> None:
    """`exosim design` and its subcommands setting, device and profile."""
    design = commands.add_parser(
        "design",
        help="design the device: the setting for a task (setting), the parameters for a "
        "wanted support (device), the support profile for a task (profile)",
    )
    design_commands = design.add_subparsers(dest="design_command", required=True)
    _design_setting_command(design_commands)
    _design_device_command(design_commands)
    _design_profile_command(design_commands)


def _design_setting_command(design_commands: Commands) -> None:
    """`exosim design setting`: the device setting that minimises an objective."""
    setting = design_commands.add_parser(
        "setting",
        help="Free against Exo at every device setting of a grid, over trials, and the best",
    )
    setting.add_argument(
        "trials", type=Path, nargs="*", help="trial files (C3D, TRC, MCAP, .mot or .sto)"
    )
    setting.add_argument(
        "--bc-mm",
        default=None,
        help="cable arm B_c values [mm], comma-separated (default: the device's four levels)",
    )
    setting.add_argument(
        "--ba-mm", default="160,200", help="support arm B_a values [mm] (default 160,200)"
    )
    setting.add_argument(
        "--support-mode",
        choices=[m.value for m in SupportMode],
        default=SupportMode.PROFILE.value,
        help="how the device acts in Exo (default profile, the study's)",
    )
    setting.add_argument(
        "--objective",
        default="deltoid",
        help="what is minimised: deltoid, gh_mean, gh_peak, effort, opposition, or a weighted "
        "sum such as deltoid=1,opposition=20 (default deltoid)",
    )
    setting.add_argument(
        "--refine",
        action="store_true",
        help="then search B_c as continuous (20-50 mm) around the best grid level, per B_a, "
        "to 1 mm",
    )
    _criterion_argument(setting)
    _window_argument(setting)
    _subject_arguments(setting)
    _executor_arguments(setting)
    setting.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_DESIGN_SETTING_DIR,
        help=f"output folder (default {DEFAULT_DESIGN_SETTING_DIR}); the batch in DIR/batch",
    )
    setting.add_argument(
        "--quiet", action="store_true", help="a log line per finished task instead of the bar"
    )


def _demo_command(commands: Commands) -> None:
    """`exosim demo`: the bundled trial beside the study."""
    demo = commands.add_parser(
        "demo", help="the bundled overhead-screwing trial, Free against Exo, beside the study"
    )
    demo.add_argument("--out", type=Path, default=Path("results") / "demo", help="output folder")


def _synthesize_command(commands: Commands) -> None:
    """`exosim synthesize`: the bundled synthetic trials."""
    synthesize = commands.add_parser(
        "synthesize", help="write the bundled synthetic trials (markers and true joint angles)"
    )
    synthesize.add_argument("--out", type=Path, default=Path("mocap"), help="output folder")


def _ik_command(commands: Commands) -> None:
    """`exosim ik`: inverse kinematics of a trial."""
    ik = commands.add_parser("ik", help="inverse kinematics of a motion-capture trial")
    ik.add_argument("trial", type=Path, help="a C3D, TRC or MCAP file")
    ik.add_argument(
        "--markerset",
        default=None,
        help="bundled marker set name or a .toml file (default: found from the file's labels)",
    )
    ik.add_argument("--subject", default=None, help="the subject to use in a multi-subject file")
    ik.add_argument(
        "--static", type=Path, default=None, help="a static trial: scale segments, place markers"
    )
    ik.add_argument(
        "--no-register",
        action="store_true",
        help="keep the marker set's positions (do not register the markers to the subject)",
    )
    ik.add_argument(
        "--max-gap-s", type=float, default=None, help="longest gap filled [s] (default 0.1)"
    )
    ik.add_argument("--cutoff-hz", type=float, default=6.0, help="marker low-pass cut-off [Hz]")
    _up_axis_argument(ik)
    _subject_arguments(ik)
    ik.add_argument("--out", type=Path, default=DEFAULT_IK_DIR, help="output folder")
    ik.add_argument(
        "--quiet", action="store_true", help="no progress bar (none off a terminal either)"
    )
    _workers_argument(ik)


def _bound(text: str) -> tuple[str, float, float]:
    key, sep, span = text.partition("=")
    low, colon, high = span.partition(":")
    try:
        if not (sep and colon and key):
            raise ValueError
        return key, float(low), float(high)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not KEY=LOW:HIGH (e.g. cable_length_m=0.28:0.34)"
        ) from None


def _design_device_command(design_commands: Commands) -> None:
    """`exosim design device`: the Skelex parameters that deliver a target profile."""
    device = design_commands.add_parser(
        "device",
        help="the Skelex parameters, within manufacturable bounds, whose support profile comes "
        "closest to a target",
    )
    device.add_argument(
        "--target",
        type=Path,
        required=True,
        metavar="FILE",
        help="the wanted T(θ): a gauss5.json, or a CSV with shoulder_angle_deg and "
        "support_torque_Nm (as support_profile.csv)",
    )
    device.add_argument(
        "--setting-index",
        type=int,
        default=None,
        metavar="N",
        help="which profile of a file holding several (from 0; required then)",
    )
    device.add_argument(
        "--step-deg",
        type=float,
        choices=(1.0, 2.0),
        default=2.0,
        help="the target's angle step over 20°–200° (default 2)",
    )
    device.add_argument(
        "--free",
        type=lambda text: tuple(k.strip() for k in text.split(",") if k.strip()),
        default=None,
        metavar="KEYS",
        help="comma-separated parameters to fit (default EI_Nm2, initial_curvature_per_m, "
        "cable_length_m, anchor_across_m, bc_mm, ba_mm, centre_along_m, centre_across_m; "
        "base_tilt_deg may be added)",
    )
    device.add_argument(
        "--bound",
        type=_bound,
        action="append",
        default=[],
        metavar="KEY=LOW:HIGH",
        help="a narrower range for a free parameter, inside the manufacturable box (repeatable)",
    )
    device.add_argument(
        "--bc-mm",
        type=float,
        default=35.0,
        help="B_c [mm] where not free, and the first start's (default 35)",
    )
    device.add_argument(
        "--ba-mm",
        type=float,
        default=160.0,
        help="B_a [mm] where not free, and the first start's (default 160)",
    )
    device.add_argument(
        "--starts",
        type=int,
        default=8,
        metavar="K",
        help="seeded quasi-random starts besides the calibrated device (default 8)",
    )
    device.add_argument(
        "--seed", type=int, default=0, metavar="S", help="the starts' seed (default 0)"
    )
    device.add_argument(
        "--steps",
        type=int,
        default=60,
        metavar="N",
        help="least-squares steps (function evaluations) per start (default 60)",
    )
    _starts_executor_arguments(device)
    _calibration_argument(device)
    device.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_DESIGN_DEVICE_DIR,
        help=f"output folder (default {DEFAULT_DESIGN_DEVICE_DIR}); its starts/ resumes a rerun",
    )
    device.add_argument(
        "--quiet", action="store_true", help="no progress bar (none off a terminal either)"
    )


def _workers_argument(parser: argparse.ArgumentParser, *, runs: bool = False) -> None:
    what = "the inverse kinematics and the comparison" if runs else "the inverse kinematics"
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help=f"processes for {what}, in chunks of frames (default: every core)",
    )


def _criterion_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--criterion",
        choices=[c.value for c in Criterion],
        default="poly3",
        help="static optimisation's cost: poly3 sum of activations cubed (default, as AnyBody's "
        "AMMR), poly2 squared (OpenSim's), minmax the largest activation",
    )


def _window_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--window-s",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        default=None,
        help="summarise only these frames [s] (default: each arm's task phase, its elevation "
        "inside the device's 20°–200°)",
    )


def _calibration_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--calibration",
        type=Path,
        default=None,
        metavar="FILE",
        help="the device's calibrated values from FILE, in calibrated.toml's format (e.g. "
        "models/skelex/calibrated_inclined.toml; default models/skelex/calibrated.toml)",
    )


def _up_axis_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--up-axis",
        choices=[a.value for a in UpAxis],
        default=UpAxis.AUTO.value,
        help="the file's vertical axis (default auto: found from the markers; OpenSim's TRC "
        "files are y-up)",
    )


def _subject_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--subject-height-m", type=float, default=1.75, help="body height [m] (default 1.75)"
    )
    parser.add_argument(
        "--subject-mass-kg", type=float, default=75.0, help="body mass [kg] (default 75)"
    )
    parser.add_argument(
        "--sex", choices=("male", "female"), default="male", help="de Leva's masses (default male)"
    )
