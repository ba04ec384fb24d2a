"""The whole input of SOE's two PDFs, as plain frozen dataclasses.

The caller (a job that reads the database) fills these in; the builders in ``lms.reports.pdf``
only lay them out. Texts arrive already formatted for a reader ("Adhesion ratio", "≥ 80 %",
"84 %"), dates and times already in the zone the reader expects. Numbers that are drawn (plot
series, the nozzle path) stay numbers: ``times_s`` in seconds, ``points_xy_m`` in metres.

A document that could not be drawn faithfully is refused here, with a clear ``ValueError``,
rather than printed wrong: a series whose times and values differ in length, a nozzle path whose
spraying flags do not match its points.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import date, datetime


@dataclass(frozen=True)
class RequirementRow:
    """One requirement of the assignment and how the attempt did against it.

    met : True met, False not met, None not decided (the attempt ended before it could be).
    """

    metric: str
    threshold: str
    value: str
    met: bool | None


@dataclass(frozen=True)
class SeriesPlot:
    """A key metric over the attempt's time, drawn as a line chart.

    times_s   : (n,) seconds since the attempt started
    values    : (n,) the metric's values, in ``unit``
    threshold : the requirement's limit in ``unit``, drawn as a dashed line; None for none
    """

    title: str
    unit: str
    times_s: tuple[float, ...]
    values: tuple[float, ...]
    threshold: float | None = None

    def __post_init__(self) -> None:
        if len(self.times_s) != len(self.values):
            raise ValueError(
                f"plot {self.title!r}: {len(self.times_s)} times but {len(self.values)} values; "
                "each value needs its time"
            )


@dataclass(frozen=True)
class NozzlePath:
    """Where the nozzle went, seen from above or unrolled onto the wall (the caller decides).

    points_xy_m  : (n, 2) positions in metres, in the order the nozzle visited them
    spraying     : (n,) whether concrete was sprayed at each point; None when not recorded
    outline_xy_m : (m, 2) the outline of the area to spray, in the same metres; () for none
    """

    points_xy_m: tuple[tuple[float, float], ...]
    spraying: tuple[bool, ...] | None
    outline_xy_m: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        if self.spraying is not None and len(self.spraying) != len(self.points_xy_m):
            raise ValueError(
                f"nozzle path: {len(self.points_xy_m)} points but {len(self.spraying)} spraying "
                "flags; each point needs its flag"
            )


@dataclass(frozen=True)
class Difference:
    """A metric on which the server's replay disagreed with the station."""

    metric: str
    station: str
    replay: str


@dataclass(frozen=True)
class Verification:
    """What the server's replay of the attempt found.

    status : e.g. "verified", "rejected", "awaiting verification"
    """

    status: str
    summary: str
    differences: tuple[Difference, ...] = ()


@dataclass(frozen=True)
class Override:
    """An instructor's change of the grade, with the reason they gave."""

    at: datetime
    by: str
    reason: str
    change: str


@dataclass(frozen=True)
class Comment:
    """An instructor's comment on the attempt."""

    at: datetime
    by: str
    text: str


@dataclass(frozen=True)
class AttemptReport:
    """Everything the attempt report shows.

    score             : 0..100, None when the attempt was not scored
    ended             : why the attempt ended, e.g. "All requirements met" or "600 s passed"
    key_figures       : (label, formatted value) pairs, e.g. ("Concrete used", "1.8 m³")
    thickness_map_png : the thickness map rendered from the stored field, None when none was stored
    thickness_legend  : the caption under the map (its colour scale in words)
    generated_at      : when the report was made, printed in the footer
    """

    student: str
    organisation: str
    assignment: str
    version: int
    date: datetime
    station: str
    outcome: str
    score: float | None
    ended: str
    requirements: tuple[RequirementRow, ...]
    key_figures: tuple[tuple[str, str], ...]
    thickness_map_png: bytes | None
    thickness_legend: str
    plots: tuple[SeriesPlot, ...]
    nozzle_path: NozzlePath | None
    verification: Verification
    overrides: tuple[Override, ...]
    comments: tuple[Comment, ...]
    generated_at: datetime
    lms_name: str = "SOE"


@dataclass(frozen=True)
class CertificateDocument:
    """Everything the certificate shows.

    passed      : (assignment title, its key figures as one line) for each assignment passed
    verify_url  : the public verification page, encoded exactly in the QR code
    status_note : printed prominently when set, e.g. "Revoked on 2025-05-02: reason"
    """

    holder: str
    organisation: str
    course: str
    course_version: str
    issued: date
    valid_until: date
    passed: tuple[tuple[str, str], ...]
    code: str
    verify_url: str
    status_note: str = ""
    issuer: str = "SOE"
