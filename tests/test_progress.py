"""The progress bars of `exosim trial` and `exosim ik`: frames counted, drawn on a terminal
only."""

import io
from pathlib import Path

import pytest

import exosim.app.progress
from exosim.app.ik_job import IKJob, run_ik_job
from exosim.app.progress import counted_bar, frame_bar
from exosim.comparison.pipeline import SupportMode, TrialSettings, compare, comparison_frames
from exosim.mocap.ik_chunks import BLOCK_FRAMES
from exosim.mocap.kinematics import kinematics_from_angles
from exosim.mocap.opensim_files import JointAngles, read_mot

TRUTH = Path(__file__).resolve().parents[1] / "mocap" / "overhead_screwing_truth.mot"
TRIAL = TRUTH.with_name("overhead_screwing.c3d")


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize(("stream", "quiet"), [(io.StringIO(), False), (_Terminal(), True)])
def test_no_bar_when_quiet_or_off_a_terminal(stream, quiet):
    with frame_bar(10, desc="trial", quiet=quiet, stream=stream) as progress:
        assert progress is None
    assert stream.getvalue() == ""


def test_a_terminal_gets_a_bar_of_frames_erased_at_the_end(monkeypatch):
    monkeypatch.setattr(exosim.app.progress, "DELAY_S", 0.0)
    stream = _Terminal()
    with frame_bar(10, desc="trial", stream=stream) as progress:
        progress(4)
        assert "trial:" in stream.getvalue() and "/10 [" in stream.getvalue()
    assert stream.getvalue().endswith("\r")  # leave=False: the line is cleared


def test_compare_reports_every_frame_once(human):
    truth = read_mot(TRUTH)
    frames = slice(800, 1100)  # more than one step of the batch
    angles = JointAngles(truth.names, truth.times_s[frames], truth.values[frames])
    kinematics = kinematics_from_angles(human, angles)
    settings = TrialSettings(support_mode=SupportMode.IDEAL)
    reports: list[int] = []
    compare(human, kinematics, "held", settings, progress=reports.append)
    # 300 frames: 37 segments of at least 8 frames asked, so 34 segments of 9 (the last
    # of 3); a step takes the next frame of each segment still running
    assert reports == [34] * 3 + [33] * 6
    assert sum(reports) == comparison_frames(300, settings)
    assert comparison_frames(300, TrialSettings(support_mode=SupportMode.PROFILE)) == 600


@pytest.mark.parametrize(("stream", "quiet"), [(io.StringIO(), False), (_Terminal(), True)])
def test_no_counted_bar_when_quiet_or_off_a_terminal(stream, quiet):
    with counted_bar(desc="trial IK", quiet=quiet, stream=stream) as progress:
        assert progress is None
    assert stream.getvalue() == ""


def test_a_counted_bar_takes_its_total_from_the_first_report(monkeypatch):
    monkeypatch.setattr(exosim.app.progress, "DELAY_S", 0.0)
    silent = _Terminal()
    with counted_bar(desc="trial IK", stream=silent):
        pass  # a run that reports nothing (a .mot trial) draws nothing
    assert silent.getvalue() == ""
    stream = _Terminal()
    with counted_bar(desc="trial IK", stream=stream) as progress:
        progress(4, 60)
        assert "trial IK:" in stream.getvalue() and "/60 [" in stream.getvalue()
    assert stream.getvalue().endswith("\r")


def test_a_counted_bar_names_what_it_counts(monkeypatch):
    monkeypatch.setattr(exosim.app.progress, "DELAY_S", 0.0)
    stream = _Terminal()
    with counted_bar(desc="design starts", stream=stream, unit="start") as progress:
        progress(1, 9)
        assert "design starts:" in stream.getvalue() and "start/s" in stream.getvalue()


def test_the_ik_job_reports_every_frame_it_solves_once():
    reports: list[tuple[int, int]] = []
    run_ik_job(IKJob(trial_path=TRIAL), progress=lambda *report: reports.append(report))
    # 2000 frames: registration solves 400 spread frames as a sequence of their own, then
    # after each of its four passes, then inverse kinematics solves all 2000.
    total = 5 * 400 + 2000
    assert {report_total for _, report_total in reports} == {total}
    assert sum(frames for frames, _ in reports) == total
    assert max(frames for frames, _ in reports) <= BLOCK_FRAMES
