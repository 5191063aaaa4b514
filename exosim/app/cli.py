"""The `exosim` command. Thin: parses options and calls the library.

Each command imports what it uses inside its function, so that a command (and
``--help``) loads only its own libraries: MuJoCo, SciPy, matplotlib, rerun and Dask
take seconds together (`tests/test_cli_imports.py`).

Errors a user can cause are printed as one sentence, without a traceback, and the
command exits with status 1 (2 for a malformed command line, as argparse does).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from exosim.app.cli_parser import build_parser
from exosim.app.outputs import check_output_dir, check_output_file, output_folder
from exosim.comparison.support_mode import SupportMode
from exosim.dynamics.criterion import Criterion
from exosim.errors import ExosimError, SettingError
from exosim.exo.params import SkelexParameters, load_parameters
from exosim.exo.search import Search
from exosim.mocap.up_axis import UpAxis

__all__ = ["main"]

# hidden staging a killed run leaves in its output folder (the next run removes them)
STALE_PATTERNS = (".trial-*", ".profile-*", ".design-*", ".*.tmp.*")
OPTION_NAMES = ("B_c (--bc-mm)", "B_a (--ba-mm)")  # how a setting's messages name the two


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
    if args.restarts < 0:
        raise SettingError(f"--restarts must be 0 or more, not {args.restarts}.")
    reference = load_reference_paths(folder)
    elbow = load_elbow_reference()
    kept = load_muscle_paths() if DEFAULT_PATHS_PATH.exists() else {}
    fits = fit_paths(
        reference,
        folder,
        muscles,
        extra=elbow,
        current=kept,
        jobs=args.jobs,
        turned=args.turned_sides,
        restarts=args.restarts,
        seed=args.seed,
        progress=print,
    )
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
        from exosim.exo.skelex import check_setting_mm
        from exosim.model.export import assets_dir_for, check_xml_path, export_human

        check_xml_path(args.out)
        if args.device is not None:
            check_setting_mm(args.bc_mm, args.ba_mm, load_parameters(), names=OPTION_NAMES)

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
    from exosim.model.reference import (
        COORDINATES,
        load_held_out_reference,
        load_reference_paths,
        load_rotation_reference,
    )
    from exosim.model.reference_jumps import away_from_jumps, load_path_jumps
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
    tables = reference_report.FURTHER_TABLES
    for key in ("mobl_arms_paths", *tables):
        report[key] = None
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
        rotation = load_rotation_reference()
        rotations = rotation.poses_deg[:, COORDINATES.index("shoulder_rot")]
        grids = {
            "mobl_arms_paths_away_from_jumps": away_from_jumps(reference, load_path_jumps()),
            "mobl_arms_paths_held_out": load_held_out_reference(),
            "mobl_arms_paths_external_rotation": rotation.subset(rotations < 0.0),
            "mobl_arms_paths_internal_rotation": rotation.subset(rotations > 0.0),
        }
        if args.max_plane_deg is not None:  # no table where none of its poses is left
            for key, grid in grids.items():
                planes = grid.poses_deg[:, COORDINATES.index("elv_angle")]
                grids[key] = grid.subset(planes <= args.max_plane_deg)
        for key, grid, where, source in (
            ("mobl_arms_paths", reference, "poses", ""),
            *((k, grids[k], *tables[k]) for k in tables),
        ):
            if len(grid.poses_deg):
                comparison = reference_report.compare_with_reference(mobl_human, grid)
                report[key] = reference_report.comparison_dict(comparison)
                table = reference_report.comparison_lines(report[key], where=where, source=source)
                lines += ["", *table]
    print(json.dumps(report, indent=2) if args.json else "\n".join(lines))


def _ik(args: argparse.Namespace) -> None:
    import numpy as np

    from exosim.app.ik_job import IKJob, run_ik_job, write_ik_outputs
    from exosim.app.preflight import check_trial_path
    from exosim.app.progress import counted_bar
    from exosim.mocap.ik import IKSettings
    from exosim.mocap.kinematics import MotionProcessing
    from exosim.model import Subject

    gap = {} if args.max_gap_s is None else {"max_gap_s": args.max_gap_s}
    ik = IKSettings(workers=_ik_workers(args))
    out = check_output_dir(args.out)
    job = IKJob(
        trial_path=args.trial,
        marker_set=args.markerset,
        subject_name=args.subject,
        subject=Subject(height_m=args.subject_height_m, mass_kg=args.subject_mass_kg, sex=args.sex),
        static_path=args.static,
        register=not args.no_register,
        processing=MotionProcessing(marker_cutoff_hz=args.cutoff_hz, ik=ik, **gap),
        up_axis=UpAxis(args.up_axis),
    )
    check_trial_path(args.trial, markers_only=True)
    with output_folder(out, stale=STALE_PATTERNS):
        with counted_bar(desc=f"{args.trial.stem} IK", quiet=args.quiet) as progress:
            result = run_ik_job(job, progress=progress, keep_markers=False)
        written = write_ik_outputs(result, out)
    ik = result.motion.ik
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


def _ik_workers(args: argparse.Namespace) -> int:
    """The processes inverse kinematics (and a trial's runs of frames) run on:
    --workers, or every core."""
    from exosim.app.batch.run import available_cores

    if args.workers is None:
        return available_cores()
    if args.workers < 1:
        raise SettingError(f"--workers must be at least 1, not {args.workers}.")
    return args.workers


def _trial(args: argparse.Namespace) -> None:
    from exosim.app.preflight import check_mcap_times, check_trial_path, check_window
    from exosim.app.progress import counted_bar, frame_bar
    from exosim.app.provenance import provenance
    from exosim.app.trial_job import (
        TrialJob,
        compare_and_write_in_runs,
        compare_prepared,
        prepare_trial,
        write_trial_outputs,
    )
    from exosim.app.trial_summary import summary_lines
    from exosim.comparison.pipeline import TrialSettings, comparison_frames
    from exosim.exo.profile import read_gauss5
    from exosim.mocap.ik import IKSettings
    from exosim.mocap.kinematics import MotionProcessing
    from exosim.model import Subject
    from exosim.review.figure_process import FigureProcess

    _check_settings([args.bc_mm], [args.ba_mm], args.calibration)
    processing = MotionProcessing(ik=IKSettings(workers=_ik_workers(args)))
    settings = TrialSettings(
        bc_mm=args.bc_mm,
        ba_mm=args.ba_mm,
        support_mode=SupportMode(args.support_mode),
        criterion=Criterion(args.criterion),
        stability=not args.no_stability,
        passive_forces=args.passive_forces,
        window_s=tuple(args.window_s) if args.window_s else None,
        support_profile=args.support_profile,
        calibration=args.calibration,
    )
    if settings.support_profile is not None:
        read_gauss5(settings.support_profile)
    if args.rerun_every is not None and args.rerun_every < 1:
        raise SettingError(
            f"--rerun-every must be at least 1 (every Nth frame in 3D), got {args.rerun_every}."
        )
    if args.mcap_every is not None and args.mcap_every < 1:
        raise SettingError(
            f"--mcap-every must be at least 1 (every Nth frame in 3D), got {args.mcap_every}."
        )
    if args.rerun is not None:
        check_output_file(args.rerun, option="--rerun", suffixes=(".rrd",))
    if args.mcap is not None:
        check_output_file(args.mcap, option="--mcap", suffixes=(".mcap",))
    out = check_output_dir(args.out or Path("results") / args.trial.stem)
    check_trial_path(args.trial)
    check_window(args.trial, settings.window_s, subject=args.subject)
    if args.mcap is not None:
        check_mcap_times(args.trial, subject=args.subject)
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
        processing=processing,
        mobl_body=args.body == "mobl-arms",
    )
    whole = args.rerun is not None or args.mcap is not None or args.opensim
    with output_folder(out, stale=STALE_PATTERNS), FigureProcess() as figures:
        with counted_bar(desc=f"{args.trial.stem} IK", quiet=args.quiet) as progress:
            prepared = prepare_trial(job, progress=progress, keep_markers=whole)
        total = comparison_frames(prepared.motion.times_s.size, settings)
        made_by = provenance(args.command_line, trial_path=args.trial)
        with frame_bar(total, desc=prepared.name, quiet=args.quiet) as progress:
            if whole:  # the review files need every frame's whole result
                outcome = compare_prepared(
                    prepared, job.settings, emg_map=job.emg_map, progress=progress
                )
            else:
                outcome, written = compare_and_write_in_runs(
                    prepared,
                    job.settings,
                    out,
                    provenance=made_by,
                    emg_map=job.emg_map,
                    progress=progress,
                    workers=processing.ik.workers,
                    figures=figures,
                )
        if whole:
            written = write_trial_outputs(
                outcome, out, provenance=made_by, opensim=args.opensim, figures=figures
            )
            written += _write_reviews(args, outcome, prepared)
    print("\n".join(summary_lines(outcome)))
    print(f"wrote {len(written)} files to {out}/")


def _write_reviews(args: argparse.Namespace, outcome, prepared) -> list[Path]:
    """The rerun recording and the Foxglove scene the options ask for (each imports its
    library, rerun or Foxglove's schemas, only when asked for)."""
    trial = prepared.trial
    markers = {
        "markers_m": trial.markers_m if trial is not None else None,
        "marker_labels": trial.marker_labels if trial is not None else (),
    }
    written = []
    if args.rerun is not None:
        from exosim.review.recording import write_review

        written.append(
            write_review(
                outcome.human, outcome.comparison, args.rerun, every=args.rerun_every, **markers
            )
        )
    if args.mcap is not None:
        from exosim.review.foxglove_scene import write_foxglove_scene

        written.append(
            write_foxglove_scene(
                outcome.human, outcome.comparison, args.mcap, every=args.mcap_every, **markers
            )
        )
    return written


def _view(args: argparse.Namespace) -> None:
    from exosim.review.viewer import view

    print(view(args.path))


def _check_settings(
    bc_mm: Sequence[float], ba_mm: Sequence[float], calibration: Path | None = None
) -> SkelexParameters:
    """The device's parameters (`calibration` as --calibration gives it), with every B_c
    and B_a the options give inside the device's range (SettingError naming the option
    otherwise; ModelError for a bad calibration file)."""
    from exosim.exo.skelex import check_setting_mm

    params = load_parameters(calibration=calibration)
    for bc in bc_mm:
        for ba in ba_mm:
            check_setting_mm(bc, ba, params, names=OPTION_NAMES)
    return params


def _device(args: argparse.Namespace) -> None:
    from exosim.app.device_check import main_lines

    if args.figure is not None:
        check_output_file(args.figure, option="--figure", suffixes=(".png",))
    if args.links < 1:
        raise SettingError(f"--links must be at least 1, got {args.links}.")
    params = _check_settings(args.bc_mm, args.ba_mm, args.calibration)
    lines = main_lines(
        args.bc_mm,
        args.ba_mm,
        as_json=args.json,
        n_links=args.links,
        figure=args.figure,
        human=args.human,
        params=params,
    )
    print("\n".join(lines))


def _design_profile(args: argparse.Namespace) -> None:
    import dataclasses

    from exosim.app.design.profile_job import (
        ProfileDesignJob,
        check_uncovered,
        design_lines,
        run_profile_design,
    )
    from exosim.app.preflight import check_trial_path
    from exosim.app.progress import frame_bar
    from exosim.app.provenance import provenance
    from exosim.comparison.objectives import parse_objective
    from exosim.comparison.pipeline import TrialSettings
    from exosim.exo.profile_form import device_settings, make_form
    from exosim.processes import available_cores

    make_form(args.form, knots=args.knots)
    check_uncovered(args.form, args.uncovered)
    for option, value in (
        ("--peak-Nm", args.peak_Nm),
        ("--max-slope-Nm-per-deg", args.max_slope_Nm_per_deg),
    ):
        if value is not None and not value > 0:
            raise SettingError(
                f"{option} must be positive, not {value:g}; a passive device's limit is above 0."
            )
    _check_cluster_options(args)
    workers = args.workers if args.workers is not None else available_cores()
    for option, value, least in (
        ("--starts", args.starts, 0),
        ("--iterations", args.iterations, 1),
        ("--workers", workers, 1),
    ):
        if value < least:
            raise SettingError(f"{option} must be at least {least}, not {value}.")
    objective = parse_objective(args.objective)
    settings = device_settings(load_parameters(calibration=args.calibration))
    for path in (*args.trials, *args.holdout):
        check_trial_path(path)
    job = ProfileDesignJob(
        trials=tuple(args.trials),
        holdout=tuple(args.holdout),
        objective=objective,
        objective_text=args.objective,
        form=args.form,
        knots=args.knots,
        uncovered=args.uncovered,
        peak_Nm=args.peak_Nm,
        max_slope_Nm_per_deg=args.max_slope_Nm_per_deg,
        starts=args.starts,
        seed=args.seed,
        iterations=args.iterations,
        settings=TrialSettings(
            support_mode=SupportMode.IDEAL,
            criterion=Criterion(args.criterion),
            stability=not args.no_stability,
            calibration=args.calibration,
        ),
        workers=workers,
    )
    out = check_output_dir(args.out)
    budget = (len(settings) + args.starts) * (args.iterations + 1)  # SLSQP may stop sooner
    with output_folder(out, stale=STALE_PATTERNS), contextlib.ExitStack() as stack:
        client = None
        if args.executor == "dask":
            from exosim.app.batch.dask_executor import dask_client

            # the evaluations' many arrays are slow when every free is trimmed
            client = stack.enter_context(dask_client(args.scheduler, workers, trim_memory=False))
        made_by = provenance(args.command_line)
        with frame_bar(budget, desc="design profile", quiet=args.quiet, unit="evaluation") as bar:
            design, written = run_profile_design(
                job, out, provenance=dataclasses.asdict(made_by), progress=bar, client=client
            )
    for line in design_lines(design):
        print(line)
    print(f"wrote {len(written)} files to {out}/")


def _batch(args: argparse.Namespace) -> int:
    from exosim.app.batch import run_batch_command

    return run_batch_command(
        args.config,
        executor=args.executor,
        scheduler=args.scheduler,
        workers=args.workers,
        out=args.out,
        quiet=args.quiet,
        command=args.command_line,
    )


def _mm_values(text: str, option: str) -> tuple[float, ...]:
    """A comma-separated list of millimetres, e.g. ``20,35,50``."""
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise SettingError(
            f"{option} {text!r} is not a comma-separated list of numbers; write e.g. 20,35,50."
        ) from None


def _design_setting(args: argparse.Namespace) -> int:
    from exosim.app.design.setting_job import SettingDesign, run_design_setting
    from exosim.comparison.objectives import parse_objective
    from exosim.model import Subject

    if args.bc_mm is None:
        bc_mm = tuple(bc * 1000 for bc in load_parameters().bc_levels_m)
    else:
        bc_mm = _mm_values(args.bc_mm, "--bc-mm")
    design = SettingDesign(
        trials=tuple(args.trials),
        bc_mm=bc_mm,
        ba_mm=_mm_values(args.ba_mm, "--ba-mm"),
        support_mode=SupportMode(args.support_mode),
        objective=parse_objective(args.objective),
        refine=args.refine,
        criterion=Criterion(args.criterion),
        window_s=tuple(args.window_s) if args.window_s else None,
        subject=Subject(height_m=args.subject_height_m, mass_kg=args.subject_mass_kg, sex=args.sex),
    )
    result = run_design_setting(
        design,
        out_dir=check_output_dir(args.out),
        executor=args.executor,
        scheduler=args.scheduler,
        workers=args.workers,
        quiet=args.quiet,
        command=args.command_line,
    )
    print("\n".join(result.lines()))
    if result.failed_tasks:
        print(f"{result.failed_tasks} tasks failed; see {result.batch_dir / 'summary.csv'}")
    print(f"wrote {', '.join(str(p) for p in result.files)} and the batch in {result.batch_dir}/")
    return 1 if result.failed_tasks else 0


def _demo(args: argparse.Namespace) -> None:
    from exosim.app.demo import comparison_lines, run_demo
    from exosim.app.trial_summary import summary_lines

    out = check_output_dir(args.out)
    with output_folder(out, stale=STALE_PATTERNS):
        outcome, written = run_demo(out, command=args.command_line)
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

    params = _check_settings(args.bc_mm, args.ba_mm, args.calibration)
    angles = angle_sweep_deg(args.from_deg, args.to_deg, args.step_deg)
    out = check_output_dir(args.out)
    with output_folder(out, stale=STALE_PATTERNS):
        results = run_profiles(args.bc_mm, args.ba_mm, angles, params=params)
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
    from exosim.exo.params import DEFAULT_CALIBRATED_PATH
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


def _design(args: argparse.Namespace) -> int | None:
    commands = {"setting": _design_setting, "device": _design_device, "profile": _design_profile}
    return commands[args.design_command](args)


def _check_cluster_options(args: argparse.Namespace) -> None:
    """--scheduler only with --executor dask, and without --workers (its cluster has its
    own)."""
    if args.scheduler is not None and args.executor != "dask":
        raise SettingError("A scheduler address needs the dask executor (--executor dask).")
    if args.scheduler is not None and args.workers is not None:
        raise SettingError(
            "--workers sizes a cluster started for the run; the cluster at --scheduler has its "
            "own workers, so drop one of the two."
        )


def _design_device(args: argparse.Namespace) -> None:
    from exosim.app.design.device_job import (
        STARTS_DIR,
        evaluate_design,
        summary_lines,
        write_design,
    )
    from exosim.app.progress import counted_bar
    from exosim.exo.design_starts import design_device
    from exosim.exo.design_target import read_target
    from exosim.exo.device_design import DEFAULT_FREE, design_problem
    from exosim.processes import available_cores

    for name, least in (("starts", 0), ("steps", 1), ("workers", 1)):
        value = getattr(args, name)
        if value is not None and value < least:
            raise SettingError(f"--{name} must be at least {least}, got {value}.")
    _check_cluster_options(args)
    narrowed = {}
    for key, low, high in args.bound:
        if key in narrowed:
            raise SettingError(f"--bound {key} is given twice; give each parameter's once.")
        narrowed[key] = (low, high)
    params = load_parameters(calibration=args.calibration)
    target = read_target(args.target, step_deg=args.step_deg, setting_index=args.setting_index)
    problem = design_problem(
        target,
        params,
        bc_mm=args.bc_mm,
        ba_mm=args.ba_mm,
        free=args.free or DEFAULT_FREE,
        narrowed=narrowed,
        max_steps=args.steps,
    )
    out = check_output_dir(args.out)
    command = " ".join(args.command_line)
    workers = args.workers or available_cores()
    with output_folder(out, stale=STALE_PATTERNS), contextlib.ExitStack() as stack:
        runner = None
        if args.executor == "dask":
            from exosim.app.batch.dask_executor import dask_client, map_completed
            from exosim.exo.design_starts import fit_start

            client = stack.enter_context(dask_client(args.scheduler, workers))

            def runner(problem, seed, indices):
                return map_completed(client, fit_start, [(problem, seed, i) for i in indices])

        with counted_bar(desc="design starts", quiet=args.quiet, unit="start") as progress:
            result = design_device(
                problem,
                starts=args.starts,
                seed=args.seed,
                workers=workers,
                store_dir=out / STARTS_DIR,
                progress=progress,
                runner=runner,
            )
        outcome = evaluate_design(result)
        write_design(outcome, out, command=command)
    print("\n".join(summary_lines(outcome, out)))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line (`argv`, default ``sys.argv[1:]``); returns the exit status.

    The reports quote the command as ``sys.argv``, or as ``exosim`` and `argv` when given.
    """
    args = build_parser().parse_args(argv)
    args.command_line = tuple(sys.argv) if argv is None else ("exosim", *argv)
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
            "design": _design,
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
