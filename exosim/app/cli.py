"""The `exosim` command. Thin: parses options and calls the library.

Errors a user can cause are printed as one sentence, without a traceback, and the
command exits with status 1 (2 for a malformed command line, as argparse does).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from exosim.app.outputs import check_output_dir, check_output_file, output_folder
from exosim.comparison.pipeline import SupportMode
from exosim.dynamics.recruitment import Criterion
from exosim.errors import ExosimError, SettingError
from exosim.exo.calibrate import Search
from exosim.mocap.vertical import UpAxis

__all__ = ["main"]

DEFAULT_PROFILE_DIR = Path("results") / "profile"
DEFAULT_IK_DIR = Path("results") / "ik"
# hidden staging a killed run leaves in its output folder (the next run removes them)
STALE_PATTERNS = (".trial-*", ".profile-*", ".*.tmp.*")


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


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exosim", description="Open human–exoskeleton musculoskeletal simulation."
    )
    commands = parser.add_subparsers(dest="command", required=True)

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
    trial.add_argument(
        "--criterion",
        choices=[c.value for c in Criterion],
        default="poly3",
        help="static optimisation's cost: poly3 sum of activations cubed (default, as AnyBody's "
        "AMMR), poly2 squared (OpenSim's), minmax the largest activation",
    )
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
    trial.add_argument(
        "--window-s",
        type=float,
        nargs=2,
        metavar=("START", "END"),
        default=None,
        help="summarise only these frames [s] (default: each arm's task phase, its elevation "
        "inside the device's 20°–200°)",
    )
    trial.add_argument(
        "--no-stability", action="store_true", help="drop the glenohumeral stability constraint"
    )
    trial.add_argument(
        "--passive-forces",
        action="store_true",
        help="let the muscles' passive forces act (OpenSim's static optimisation leaves them out)",
    )
    trial.add_argument(
        "--markerset",
        default=None,
        help="marker set name or .toml file (default: found from the file's labels)",
    )
    trial.add_argument("--subject", default=None, help="the subject in a multi-subject file")
    trial.add_argument("--static", type=Path, default=None, help="a static trial to scale on")
    _up_axis_argument(trial)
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
        "--opensim",
        action="store_true",
        help="also write OpenSim's files: StaticOptimization's activations and forces, "
        "JointReaction's glenohumeral force, the joint angles as .mot (MoBL-ARMS's names)",
    )
    trial.add_argument(
        "--quiet", action="store_true", help="no progress bar (none off a terminal either)"
    )
    view = commands.add_parser("view", help="open a rerun recording (.rrd)")
    view.add_argument("path", type=Path, help="the recording")
    batch = commands.add_parser(
        "batch", help="every (trial, device setting) of a TOML config, in parallel; reruns resume"
    )
    batch.add_argument("config", type=Path, help="the batch's TOML file")
    batch.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local: a process pool (default); dask: a Dask cluster",
    )
    batch.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://host:8786); without it --executor dask starts a LocalCluster",
    )
    batch.add_argument("--workers", type=int, default=None, help="worker processes (one per core)")
    batch.add_argument(
        "--out", type=Path, default=None, help="output folder (default results/batch/<name>)"
    )
    batch.add_argument(
        "--quiet", action="store_true", help="a log line per finished task instead of the bar"
    )
    demo = commands.add_parser(
        "demo", help="the bundled overhead-screwing trial, Free against Exo, beside the study"
    )
    demo.add_argument("--out", type=Path, default=Path("results") / "demo", help="output folder")
    synthesize = commands.add_parser(
        "synthesize", help="write the bundled synthetic trials (markers and true joint angles)"
    )
    synthesize.add_argument("--out", type=Path, default=Path("mocap"), help="output folder")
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
    return parser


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


def _fit_paths(args: argparse.Namespace) -> None:
    from exosim.model.muscle_paths import DEFAULT_PATHS_PATH, load_muscle_paths
    from exosim.model.path_fit import fit_paths
    from exosim.model.path_table import path_reports, path_table_header, write_path_table
    from exosim.model.reference import (
        DEFAULT_REFERENCE_DIR,
        REFERENCE_MUSCLES,
        load_elbow_reference,
        load_reference_paths,
    )

    folder = args.reference or DEFAULT_REFERENCE_DIR
    muscles = args.muscles or tuple(REFERENCE_MUSCLES)
    unknown = sorted(set(muscles) - set(REFERENCE_MUSCLES))
    if unknown:
        raise SettingError(
            f"Unknown muscle(s) {', '.join(unknown)}; the reference holds "
            f"{', '.join(REFERENCE_MUSCLES)}."
        )
    if args.jobs < 1:
        raise SettingError(f"--jobs must be at least 1, not {args.jobs}.")
    reference = load_reference_paths(folder)
    elbow = load_elbow_reference()
    fits = fit_paths(reference, folder, muscles, extra=elbow, jobs=args.jobs, progress=print)
    kept = load_muscle_paths() if DEFAULT_PATHS_PATH.exists() else {}
    paths = {
        m: fits[m].path if m in fits else kept[m]
        for m in REFERENCE_MUSCLES
        if m in fits or m in kept
    }
    reports = path_reports(paths, reference, elbow)
    print(path_table_header({m: reports[m] for m in muscles}))
    if args.write:
        write_path_table(paths, reports)
        print(f"wrote {DEFAULT_PATHS_PATH}")


def _model(args: argparse.Namespace) -> None:
    from exosim.model import HumanOptions, Subject, load_human

    if args.model_command == "fit-paths":
        _fit_paths(args)
        return

    subject = Subject(height_m=args.subject_height_m, mass_kg=args.subject_mass_kg, sex=args.sex)
    options = HumanOptions(subject=subject)
    if args.model_command == "export":
        from exosim.model.export import assets_dir_for, check_xml_path, export_human

        check_xml_path(args.out)
        if args.device is not None:
            from exosim.exo.params import load_parameters
            from exosim.exo.skelex import check_setting_mm

            check_setting_mm(args.bc_mm, args.ba_mm, load_parameters())

        if args.device is None:
            export_human(args.out, options)
        else:
            from exosim.exo.skelex import DeviceSetting
            from exosim.model.compose import ComposeOptions, export_composed
            from exosim.model.device import DeviceOptions

            export_composed(
                args.out,
                ComposeOptions(device=DeviceOptions(support_mode=args.support_mode), human=options),
                DeviceSetting.from_mm(args.bc_mm, args.ba_mm),
            )
        print(f"wrote {args.out} and {assets_dir_for(args.out)}/")
        print(f"view it with: python -m mujoco.viewer --mjcf {args.out}")
        return
    from exosim.model import reference_report
    from exosim.model.mobl_inertia import mobl_size_options
    from exosim.model.reference import load_reference_paths
    from exosim.model.report import model_report, report_lines

    folder = reference_report.reference_folder(args.reference)
    if folder is None and args.figures is not None:
        raise SettingError(
            "--figures draws the model beside the MoBL-ARMS reference, which is absent; "
            "give its folder with --reference."
        )
    notes = sys.stderr if args.json else sys.stdout
    report = model_report(load_human(options))
    lines = report_lines(report)
    report["mobl_arms_paths"] = None
    if folder is None:
        print(reference_report.skipped_line(), file=notes)
    else:
        reference, mobl_human = load_reference_paths(folder), load_human(mobl_size_options())
        if args.max_plane_deg is not None:
            reference = reference_report.up_to_plane(reference, args.max_plane_deg)
        if args.figures is not None:
            from exosim.review.path_figures import write_elevation_figures

            curves = [
                reference_report.elevation_curves(mobl_human, reference, c)
                for c in ("shoulder_elv", "elv_angle")
            ]
            for path in write_elevation_figures(curves, args.figures):
                print(f"wrote {path}", file=notes)
        comparison = reference_report.compare_with_reference(mobl_human, reference)
        report["mobl_arms_paths"] = reference_report.comparison_dict(comparison)
        lines += ["", *reference_report.comparison_lines(report["mobl_arms_paths"])]
    print(json.dumps(report, indent=2) if args.json else "\n".join(lines))


def _ik(args: argparse.Namespace) -> None:
    from exosim.app.ik_job import IKJob, run_ik_job, write_ik_outputs
    from exosim.app.preflight import check_trial_path
    from exosim.mocap.kinematics import MotionProcessing
    from exosim.model import Subject

    gap = {} if args.max_gap_s is None else {"max_gap_s": args.max_gap_s}
    out = check_output_dir(args.out)
    job = IKJob(
        trial_path=args.trial,
        marker_set=args.markerset,
        subject_name=args.subject,
        subject=Subject(height_m=args.subject_height_m, mass_kg=args.subject_mass_kg, sex=args.sex),
        static_path=args.static,
        register=not args.no_register,
        processing=MotionProcessing(marker_cutoff_hz=args.cutoff_hz, **gap),
        up_axis=UpAxis(args.up_axis),
    )
    check_trial_path(args.trial, markers_only=True)
    with output_folder(out, stale=STALE_PATTERNS):
        result = run_ik_job(job)
        written = write_ik_outputs(result, out)
    ik = result.kinematics.ik
    print(
        f"trial {result.trial.name}: {ik.rms_m.size} frames at {result.trial.rate_hz:g} Hz, "
        f"marker set {result.marker_set} ({len(ik.marker_labels)} markers used)"
    )
    for note in result.trial.notes:
        print(f"note: {note}")
    if result.fit.registration is not None:
        registration = result.fit.registration
        print(
            f"markers registered: RMS {registration.rms_before_mm:.1f} -> "
            f"{registration.rms_after_mm:.1f} mm, largest move "
            f"{max(registration.moved_mm.values()):.0f} mm"
        )
    print(
        f"mean RMS marker error {np.nanmean(ik.rms_m) * 1e3:.1f} mm, "
        f"largest {np.nanmax(ik.max_m) * 1e3:.1f} mm; "
        f"{int(ik.flagged.sum())} frames flagged (RMS over "
        f"{job.processing.ik.flag_rms_mm:g} mm or not converged)"
    )
    if ik.held_coordinates:
        print(f"held (no marker determines them): {', '.join(ik.held_coordinates)}")
    print(f"wrote {', '.join(str(p) for p in written)}")


def _trial(args: argparse.Namespace) -> None:
    from exosim.app.preflight import check_trial_path, check_window
    from exosim.app.progress import frame_bar
    from exosim.app.trial_job import (
        TrialJob,
        compare_prepared,
        prepare_trial,
        summary_lines,
        write_trial_outputs,
    )
    from exosim.comparison.pipeline import TrialSettings, comparison_frames
    from exosim.exo.profile import read_gauss5
    from exosim.model import Subject

    settings = TrialSettings(
        bc_mm=args.bc_mm,
        ba_mm=args.ba_mm,
        support_mode=SupportMode(args.support_mode),
        criterion=Criterion(args.criterion),
        stability=not args.no_stability,
        passive_forces=args.passive_forces,
        window_s=tuple(args.window_s) if args.window_s else None,
        support_profile=args.support_profile,
    )
    if settings.support_profile is not None:
        read_gauss5(settings.support_profile)
    if args.rerun_every is not None and args.rerun_every < 1:
        raise SettingError(
            f"--rerun-every must be at least 1 (every Nth frame in 3D), got {args.rerun_every}."
        )
    if args.rerun is not None:
        check_output_file(args.rerun, option="--rerun", suffixes=(".rrd",))
    out = check_output_dir(args.out or Path("results") / args.trial.stem)
    check_trial_path(args.trial)
    check_window(args.trial, settings.window_s, subject=args.subject)
    job = TrialJob(
        trial_path=args.trial,
        settings=settings,
        marker_set=args.markerset,
        subject_name=args.subject,
        subject=Subject(height_m=args.subject_height_m, mass_kg=args.subject_mass_kg, sex=args.sex),
        static_path=args.static,
        register=not args.no_register,
        emg_map=tuple(_emg_pair(text) for text in args.emg),
        up_axis=UpAxis(args.up_axis),
    )
    with output_folder(out, stale=STALE_PATTERNS):
        prepared = prepare_trial(job)
        total = comparison_frames(prepared.kinematics.times_s.size, settings)
        with frame_bar(total, desc=prepared.name, quiet=args.quiet) as progress:
            outcome = compare_prepared(
                prepared, job.settings, emg_map=job.emg_map, progress=progress
            )
        written = write_trial_outputs(outcome, out, opensim=args.opensim)
        if args.rerun is not None:
            args.rerun.parent.mkdir(parents=True, exist_ok=True)
            written.append(_write_recording(outcome, prepared, args.rerun, args.rerun_every))
    print("\n".join(summary_lines(outcome)))
    print(f"wrote {len(written)} files to {out}/")


def _write_recording(outcome, prepared, path: Path, every: int | None) -> Path:
    from exosim.review.recording import write_review

    trial = prepared.trial
    return write_review(
        outcome.human,
        outcome.comparison,
        path,
        markers_m=trial.markers_m if trial is not None else None,
        marker_labels=trial.marker_labels if trial is not None else (),
        every=every,
    )


def _view(args: argparse.Namespace) -> None:
    from exosim.review.viewer import view

    print(view(args.path))


def _device(args: argparse.Namespace) -> None:
    from exosim.app.device_check import main_lines

    if args.figure is not None:
        check_output_file(args.figure, option="--figure", suffixes=(".png",))
    if args.links < 1:
        raise SettingError(f"--links must be at least 1, got {args.links}.")
    lines = main_lines(
        args.bc_mm,
        args.ba_mm,
        as_json=args.json,
        n_links=args.links,
        figure=args.figure,
        human=args.human,
    )
    print("\n".join(lines))


def _batch(args: argparse.Namespace) -> int:
    from exosim.app.batch import run_batch_command

    return run_batch_command(
        args.config,
        executor=args.executor,
        scheduler=args.scheduler,
        workers=args.workers,
        out=args.out,
        quiet=args.quiet,
    )


def _demo(args: argparse.Namespace) -> None:
    from exosim.app.demo import comparison_lines, run_demo
    from exosim.app.trial_job import summary_lines

    out = check_output_dir(args.out)
    with output_folder(out, stale=STALE_PATTERNS):
        outcome, written = run_demo(out)
    print("\n".join(summary_lines(outcome)))
    print()
    print("\n".join(comparison_lines(outcome)))
    print(f"wrote {len(written)} files to {args.out}/")


def _emg_pair(text: str) -> tuple[str, str]:
    channel, sep, muscle = text.partition("=")
    if not sep or not channel or not muscle:
        raise SettingError(f"--emg {text!r} is not CHANNEL=MUSCLE (e.g. Delt_ant=DELT1).")
    return channel, muscle


def _synthesize(args: argparse.Namespace) -> None:
    from exosim.mocap.synthetic import write_bundled_trials

    check_output_dir(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"wrote {', '.join(str(p) for p in write_bundled_trials(args.out))}")


def _profile(args: argparse.Namespace) -> None:
    from exosim.app.profile_job import angle_sweep_deg, run_profiles, summary_rows, write_outputs

    angles = angle_sweep_deg(args.from_deg, args.to_deg, args.step_deg)
    out = check_output_dir(args.out)
    with output_folder(out, stale=STALE_PATTERNS):
        results = run_profiles(args.bc_mm, args.ba_mm, angles)
        written = write_outputs(results, out)
    rows = summary_rows(results)
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    print(
        f"{'B_c mm':>7} {'B_a mm':>7} {'max F_a N':>10} {'at deg':>7} {'max T N·m':>10} "
        f"{'gauss5 rms N·m':>15}"
    )
    for row in rows:
        print(
            f"{row['bc_mm']:7g} {row['ba_mm']:7g} {row['max_support_force_N']:10.2f} "
            f"{row['max_support_angle_deg']:7g} {row['max_support_torque_Nm']:10.3f} "
            f"{row['gauss5_rms_error_Nm']:15.2e}"
        )
    print(f"wrote {', '.join(str(p) for p in written)}")


def _reach(args: argparse.Namespace) -> None:
    from exosim.exo.params import load_parameters
    from exosim.exo.reach import reach_map, reach_table, write_reach

    if args.reach < 1:
        raise SettingError(f"--reach must be at least 1, got {args.reach}.")
    out = check_output_dir(args.out if args.out is not None else Path("results") / "calibration")
    params = load_parameters()
    samples = reach_map(params, args.reach) + reach_map(params, args.reach, planar=True)
    written = write_reach(samples, out)
    for row in reach_table(samples):
        print(
            f"inclination {row['inclination_low_deg']:g}-{row['inclination_high_deg']:g}°: "
            f"{row['admissible']:.0f} of {row['samples']:.0f} admissible, "
            f"ratio >= {row['min_force_ratio']:.3f}, peak {row['min_peak_angle_deg']:.1f}-"
            f"{row['max_peak_angle_deg']:.1f}°, both targets met by {row['both_met']:.0f}"
        )
    print(f"wrote {', '.join(str(p) for p in written)}")


def _calibrate(args: argparse.Namespace) -> None:
    from exosim.exo.calibrate import calibrate, report_lines, write_calibration
    from exosim.exo.params import DEFAULT_CALIBRATED_PATH, load_parameters
    from exosim.exo.profile import DEFAULT_ANGLES_DEG

    for name in ("evaluations", "workers"):
        if getattr(args, name) < 1:
            raise SettingError(f"--{name} must be at least 1, got {getattr(args, name)}.")
    if args.reach:
        _reach(args)
        return
    fitted, results = calibrate(
        load_parameters(),
        search=Search(args.search),
        max_evaluations=args.evaluations,
        workers=args.workers,
        inclined=args.inclined,
    )
    if args.out is not None:
        from exosim.app.profile_job import run_profiles, write_outputs

        params = fitted
        levels = [bc * 1000 for bc in params.bc_levels_m]
        ba = [b * 1000 for b in params.ba_range_m]
        out = check_output_dir(args.out)
        write_outputs(run_profiles(levels, ba, DEFAULT_ANGLES_DEG, params=params), out)
    print("\n".join(report_lines(results)))
    if args.write:
        path = DEFAULT_CALIBRATED_PATH
        if args.inclined:
            path = path.with_name("calibrated_inclined.toml")
        write_calibration(fitted, results, path=path)
        print(f"wrote models/skelex/{path.name}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        commands = {
            "profile": _profile,
            "calibrate": _calibrate,
            "model": _model,
            "ik": _ik,
            "synthesize": _synthesize,
            "trial": _trial,
            "demo": _demo,
            "view": _view,
            "device": _device,
            "batch": _batch,
        }
        status = commands[args.command](args)
    except ExosimError as exc:
        print(f"exosim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("exosim: interrupted; no unfinished result was written.", file=sys.stderr)
        return 130
    return status or 0


if __name__ == "__main__":
    sys.exit(main())
