"""The reductions the study reports for its own trial (paper, abstract and section 3.2).

Its subject's recorded overhead task, Free against Exo at the subject's own setting,
B_c = 35 mm, on AnyBody's shoulder. Each is the mean (SD) over the task of the
per-frame relative reduction 100·(|Free| − |Exo|)/|Free| [%], components by absolute
value: the measure `exosim.comparison.reduction` computes.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["STUDY_BC_MM", "STUDY_REDUCTIONS_PCT", "StudyReduction"]

STUDY_BC_MM = 35.0  # paper 3.2: "a B_c of 35 mm, the same used by the subject"


@dataclass(frozen=True)
class StudyReduction:
    """One published reduction: what it is of, its mean and SD [%]."""

    label: str
    mean_pct: float
    sd_pct: float


# summary key -> the study's reduction, as published (two decimals)
STUDY_REDUCTIONS_PCT = {
    "anterior_deltoid": StudyReduction("anterior deltoid activation", 36.01, 10.73),
    "gh_antero_posterior": StudyReduction("GH antero-posterior force", 41.91, 12.17),
    "gh_distraction": StudyReduction("GH distraction force", 33.82, 12.25),
    "gh_infero_superior": StudyReduction("GH infero-superior force", 4.06, 46.49),
}
