"""The attempt report: what the PDF (:mod:`lms.reports.pdf`) shows of one attempt.

:func:`attempt_report_document` gathers it from the records (the result, its verification,
grade changes and comments) in the words of the attempt page; :func:`attempt_report_render`
renders it in both page sizes and stores the files with the result, which is what the
``attempt.report`` job does after a verification and after each grade change.
"""

from __future__ import annotations

from datetime import datetime

from django.conf import settings
from django.core.files.base import ContentFile
from django.db import transaction
from django.utils import timezone, translation
from django.utils.translation import gettext as _

from assignments.live_view import KEY_FIGURES
from assignments.models import Attempt, AttemptStatus, Result, Verification
from assignments.selectors import result_end_causes
from assignments.wording import (
    ended_sentence,
    failed_for_good_sentence,
    format_value,
    metric_title,
    requirement_sentence,
    stop_sentence,
    unit_label,
    verification_summary,
)
from lms.accounts.selectors import language_of, student_organisations
from lms.reports import documents
from lms.reports.pdf import attempt_report_pdf
from simulator import metrics

PAGE_SIZES = ("A4", "letter")

_OP_SIGNS = {">=": "≥", ">": ">", "<=": "≤", "<": "<", "==": "="}
# The metrics plotted over time in a report: the key figures a reader compares first.
PLOTTED = (metrics.ADHESION_RATIO, metrics.WASTE_RATIO, metrics.THICKNESS_MEAN_MM, metrics.COVERAGE_RATIO)


def _person(user) -> str:
    return user.get_full_name() or user.username


def _passed_words(passed: bool) -> str:
    return _("passed") if passed else _("not passed")


def end_sentences(result: Result) -> list[str]:
    """How the attempt ended, in words: the requirements that could no longer be met, the
    ending conditions reached, the stop from outside."""
    failed, reached, stopped = result_end_causes(result)
    sentences = [failed_for_good_sentence(r.metric, r.op, r.value, r.region, value) for r, value in failed]
    sentences += [ended_sentence(c.metric, c.op, c.value, c.region) for c in reached]
    if stopped:
        sentences.append(stop_sentence(stopped))
    return sentences


def _requirement_rows(result: Result) -> tuple[documents.RequirementRow, ...]:
    rows = []
    for outcome in result.outcomes:
        name = outcome["metric"]
        region = outcome.get("region")
        title = requirement_sentence(name, outcome["op"], outcome["value"], region).split(":")[0]
        met = {"met": True, "failed": False}.get(outcome["state"])
        if met is None and result.attempt.status != AttemptStatus.LAUNCHED:
            met = False  # a requirement not met by the end was not met
        rows.append(documents.RequirementRow(
            metric=title, threshold=f"{_OP_SIGNS[outcome['op']]} {format_value(name, outcome['value'])}",
            value=format_value(name, outcome["current"]), met=met))
    return tuple(rows)


def _plots(result: Result, scenario) -> tuple[documents.SeriesPlot, ...]:
    times = result.series.get(metrics.TIME_S.name) or []
    if len(times) < 2:
        return ()
    thresholds = {}
    for outcome in result.outcomes:
        if not outcome.get("region"):
            thresholds.setdefault(outcome["metric"], outcome["value"])
    plots = []
    for metric in PLOTTED:
        values = result.series.get(metric.name)
        if not values:
            continue
        scale = 100.0 if metric.unit == "ratio" else 1.0
        threshold = thresholds.get(metric.name)
        if metric is metrics.THICKNESS_MEAN_MM and threshold is None:
            threshold = scenario.target_thickness_mm
        plots.append(documents.SeriesPlot(
            title=metric_title(metric.name), unit=unit_label(metric) or metric.unit,
            times_s=tuple(times), values=tuple(v * scale for v in values),
            threshold=None if threshold is None else threshold * scale))
    return tuple(plots)


def _verification(attempt: Attempt, verification: Verification | None) -> documents.Verification:
    if verification is None:
        status = (_("awaiting verification") if attempt.status == AttemptStatus.FINISHED
                  else str(attempt.get_status_display()))
        return documents.Verification(status=status.lower(), summary=_(
            "The server has not replayed this attempt's session log yet; it counts once it is verified."))
    differences = tuple(
        documents.Difference(metric=difference_title(d["key"]),
                             station=difference_value(d["key"], d["station"], exact=True),
                             replay=difference_value(d["key"], d["replay"], exact=True))
        for d in verification.differences)
    return documents.Verification(status=_("verified") if verification.verified else _("rejected"),
                                  summary=verification_summary(verification), differences=differences)


def difference_title(key: str) -> str:
    """A differing statistic's name in words: its metric's title and region."""
    try:
        metric, region = metrics.split_qualified(key)
    except (KeyError, ValueError):
        return key.replace("_", " ")
    return metric_title(metric.name) + (f" ({region})" if region else "")


def difference_value(key: str, value: float | None, *, exact: bool = False) -> str:
    """A station's or a replay's value of a differing statistic in its unit ("—" for none);
    ``exact`` adds every digit, which is what tells two close values apart."""
    if value is None:
        return "—"
    try:
        metric, _ = metrics.split_qualified(key)
    except (KeyError, ValueError):
        return f"{value:.6g}"
    text = format_value(metric.name, value)
    return f"{text} ({value!r})" if exact else text


def _path(verification: Verification | None) -> documents.NozzlePath | None:
    path = verification.nozzle_path if verification is not None else {}
    if not path or len(path.get("x", ())) < 2:
        return None
    return documents.NozzlePath(points_xy_m=tuple(zip(path["x"], path["y"], strict=True)),
                                spraying=tuple(path["spraying"]))


def _map_png(result: Result, verification: Verification | None) -> bytes | None:
    stored = verification.thickness_map if verification is not None and verification.thickness_map else None
    if stored is None:
        return None
    with stored.open("rb") as handle:
        return handle.read()


def attempt_report_document(attempt: Attempt, *, now: datetime | None = None) -> documents.AttemptReport:
    """The report of a finished attempt (one with a result)."""
    result = attempt.result
    verification = Verification.objects.filter(result=result).first()
    scenario = attempt.version.to_scenario()
    student = attempt.student
    organisations = ", ".join(o.name for o in student_organisations(student)) or "—"
    figures = tuple((metric_title(m.name), format_value(m.name, result.stats.get(m.name)))
                    for m in KEY_FIGURES if m.name in result.stats)
    overrides = tuple(
        documents.Override(at=o.at, by=_person(o.by), reason=o.reason,
                           change=(f"{_passed_words(o.previous_passed)} ({o.previous_score:.0f}) → "
                                   f"{_passed_words(o.passed)} ({o.score:.0f})"))
        for o in result.overrides.select_related("by").order_by("at", "pk"))
    comments = tuple(documents.Comment(at=c.at, by=_person(c.by), text=c.text)
                     for c in attempt.comments.select_related("by"))
    if attempt.status == AttemptStatus.VERIFIED:
        counting = ""
    elif attempt.status == AttemptStatus.FINISHED:
        counting = " " + _("(awaiting verification: it does not count yet)")
    else:
        counting = " " + _("(it does not count)")
    outcome = _passed_words(result.final_passed) + counting
    return documents.AttemptReport(
        student=_person(student), organisation=organisations,
        assignment=attempt.version.assignment.title, version=attempt.version.number,
        date=attempt.finished_at or attempt.launched_at, station=attempt.station.name if attempt.station else "—",
        outcome=outcome, score=result.final_score, ended="; ".join(end_sentences(result)) or result.reason or "—",
        requirements=_requirement_rows(result), key_figures=figures,
        thickness_map_png=_map_png(result, verification),
        thickness_legend=_("Thickness over the sprayed surface, unwrapped: blue is bare or thin, green on the "
                           "%(target)s mm target, yellow over it, red twice the target.") % {
                               "target": format_value(metrics.THICKNESS_MEAN_MM.name, scenario.target_thickness_mm)
                               .removesuffix(" mm")},
        plots=_plots(result, scenario), nozzle_path=_path(verification),
        verification=_verification(attempt, verification), overrides=overrides, comments=comments,
        generated_at=now or timezone.now())


def report_language(attempt: Attempt) -> str:
    """The language of ``attempt``'s report: its student's (``lms.accounts.selectors.language_of``)."""
    return language_of(attempt.student)


def stored_report_current(attempt: Attempt, stored_name: str) -> bool:
    """Whether a stored report file is in the language the report is wanted in now (a student
    who changed their language gets the report afresh in the new one). The file's name ends in
    its language code; one stored before reports had languages is in ``settings.LANGUAGE_CODE``."""
    stem = stored_name.rsplit("/", 1)[-1].removesuffix(".pdf")
    stored = next((code for code, _name in settings.LANGUAGES if stem.endswith(f"-{code}")),
                  settings.LANGUAGE_CODE)
    return stored == report_language(attempt)


def attempt_report_pdf_now(attempt: Attempt, *, page_size: str) -> bytes:
    """The report of ``attempt`` rendered now, in its student's language."""
    with translation.override(report_language(attempt)):
        return attempt_report_pdf(attempt_report_document(attempt), page_size=page_size)


def attempt_report_render(*, attempt_id: int) -> Result | None:
    """Render the report of attempt ``attempt_id`` in both page sizes, in its student's language,
    and store them with its result (replacing older ones; the file's name ends in the language
    code); None for an attempt without a result."""
    attempt = (Attempt.objects.select_related("student", "version__assignment", "station", "result")
               .filter(pk=attempt_id).first())
    if attempt is None or getattr(attempt, "result", None) is None:
        return None
    language = report_language(attempt)
    with translation.override(language):
        document = attempt_report_document(attempt)
        files = {size: attempt_report_pdf(document, page_size=size) for size in PAGE_SIZES}
    with transaction.atomic():
        result = Result.objects.select_for_update().get(pk=attempt.result.pk)
        old = [result.report_a4.name, result.report_letter.name]
        result.report_a4.save(f"attempt-{attempt.pk}-a4-{language}.pdf", ContentFile(files["A4"]), save=False)
        result.report_letter.save(f"attempt-{attempt.pk}-letter-{language}.pdf", ContentFile(files["letter"]),
                                  save=False)
        result.report_rendered_at = timezone.now()
        result.save(update_fields=["report_a4", "report_letter", "report_rendered_at"])
    storage = result.report_a4.storage
    for name in old:
        if name and name not in (result.report_a4.name, result.report_letter.name):
            transaction.on_commit(lambda name=name: storage.delete(name))
    return result
