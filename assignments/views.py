"""Attempt pages: results (mine, or my students' and their grade changes), an attempt (the
student's view and the instructor's review), its thickness map, the grade override, cancelling
a launched attempt, and environment previews for the admin.

Who may open an attempt: its student, and the instructors and company admins of the student's
organisations (``lms.accounts.selectors.students_visible_to``); anyone else gets 404. Only the
instructors of the student's organisations may override the grade; the student and those
instructors may cancel a launched attempt (anyone else who may see it gets 403); the same people
see the live panel of a launched or running attempt (company admins see its status only).
Launched attempts past their expiry are expired before any of these pages reads them.
"""

from __future__ import annotations

import json

from django.contrib import messages
from django.contrib.auth.decorators import login_required
from django.core.exceptions import PermissionDenied, ValidationError
from django.http import FileResponse, Http404, HttpRequest, HttpResponse
from django.shortcuts import redirect, render
from django.utils.translation import gettext as _
from django.views.decorators.cache import cache_control
from django.views.decorators.http import require_GET, require_POST

from assignments import previews, services
from assignments.forms import AttemptCancelForm, AttemptCommentForm, GradeOverrideForm
from assignments.live_view import attempt_live_config
from assignments.models import OPEN_STATUSES, Attempt, AttemptStatus, Verification
from assignments.plots import charts_for
from assignments.report import (
    attempt_report_pdf_now,
    difference_title,
    difference_value,
    end_sentences,
    stored_report_current,
)
from assignments.selectors import (
    attempt_cancellable_by,
    attempt_watchable_by,
    attempts_of_students,
    overrides_of_students,
    result_override_problem,
    results_of,
    results_of_students,
)
from assignments.wording import (
    format_value,
    metric_title,
    requirement_sentence,
    verification_summary,
)
from lms.accounts.models import Role
from lms.accounts.selectors import (
    students_taught_by,
    students_visible_to,
    user_has_role,
    user_is_company_admin,
    user_is_instructor,
)
from lms.jobs.selectors import jobs_for_subject
from simulator import metrics

# The results page lists this many of the students' latest results and grade changes.
RESULTS_SHOWN = 50


def _attempt_or_404(request: HttpRequest, attempt_id: int) -> Attempt:
    attempt = attempts_of_students(students_visible_to(request.user)).filter(pk=attempt_id).first()
    if attempt is None:
        raise Http404("No such attempt among those you may see.")
    return attempt


def _may_grade(request: HttpRequest, attempt: Attempt) -> bool:
    return user_is_instructor(request.user) and students_taught_by(request.user).filter(pk=attempt.student_id).exists()


@login_required
@require_GET
def result_list(request: HttpRequest) -> HttpResponse:
    """A student's own graded attempts; for instructors and company admins, the latest results of
    the students they may see and the grade changes on them."""
    services.attempts_expire()
    user = request.user
    student = user_has_role(user, Role.STUDENT)
    instructor = user_is_instructor(user)
    company_admin = user_is_company_admin(user)
    context = {"student": student, "instructor": instructor, "company_admin": company_admin,
               "results": results_of(user) if student else []}
    if instructor or company_admin:
        students = students_visible_to(user).exclude(pk=user.pk)
        context["student_results"] = results_of_students(students)[:RESULTS_SHOWN]
        context["grade_changes"] = overrides_of_students(students)[:RESULTS_SHOWN]
    return render(request, "assignments/result_list.html", context)


def _outcome_rows(result) -> list[dict]:
    rows = []
    for outcome in result.outcomes:
        rows.append({
            "sentence": requirement_sentence(outcome["metric"], outcome["op"], outcome["value"], outcome["region"]),
            "value": format_value(outcome["metric"], outcome["current"]),
            "state": outcome["state"],
        })
    return rows


def _stat_rows(stats: dict[str, float]) -> list[dict]:
    rows = []
    for key, value in stats.items():
        metric, region = metrics.split_qualified(key)
        rows.append({"key": key, "title": metric_title(metric.name), "region": region or "",
                     "value": format_value(metric.name, value)})
    return rows


@login_required
@require_GET
def attempt_detail(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """An attempt: status, per-requirement outcome, thickness map; for instructors the full
    statistics, plots over time and the grade override form; while it is launched, its expiry
    and, for its student and their instructors, the cancel form; while it is launched or
    running, for them too, the live panel (``static/js/attempt_live.js``)."""
    services.attempts_expire()
    attempt = _attempt_or_404(request, attempt_id)
    result = getattr(attempt, "result", None)
    reviewer = attempt.student_id != request.user.pk
    context = {"attempt": attempt, "result": result, "reviewer": reviewer,
               "may_grade": _may_grade(request, attempt), "scenario": attempt.version.to_scenario()}
    if attempt.status == AttemptStatus.LAUNCHED and attempt_cancellable_by(attempt, request.user):
        context["cancel_form"] = AttemptCancelForm()
    if attempt.status in OPEN_STATUSES and attempt_watchable_by(attempt, request.user):
        context["live_config"] = attempt_live_config(attempt)
        context["live_config_json"] = json.dumps(context["live_config"])
    if result is not None:
        context["outcomes"] = _outcome_rows(result)
        context["ended"] = end_sentences(result)
        context["overrides"] = result.overrides.select_related("by")
        if reviewer:
            context["stats"] = _stat_rows(result.stats)
            context["charts"] = charts_for(result.series)
        if context["may_grade"] and result_override_problem(result) is None:
            context["override_form"] = GradeOverrideForm(
                result=result, initial={"passed": "1" if result.final_passed else "0"})
        if context["may_grade"]:
            context["comment_form"] = AttemptCommentForm()
        context["verification"] = Verification.objects.filter(result=result).first()
        if context["verification"] is not None:
            context["verification_summary"] = verification_summary(context["verification"])
        context["differences"] = _difference_rows(context["verification"]) if reviewer else []
        context["comments"] = attempt.comments.select_related("by")
        context["jobs"] = list(jobs_for_subject(f"attempt:{attempt.pk}"))
        context["jobs_active"] = any(job.active for job in context["jobs"])
    return render(request, "assignments/attempt_detail.html", context)


def _difference_rows(verification) -> list[dict]:
    """The metrics a rejected attempt's replay did not reproduce, for its instructors."""
    if verification is None:
        return []
    return [{"key": d["key"], "title": difference_title(d["key"]), "station": difference_value(d["key"], d["station"]),
             "replay": difference_value(d["key"], d["replay"]), "message": d["message"]}
            for d in verification.differences]


@login_required
@require_GET
def attempt_report(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """The attempt report PDF (``?size=letter`` for US Letter; A4 otherwise): the stored one
    when it is current, else rendered now."""
    attempt = _attempt_or_404(request, attempt_id)
    result = getattr(attempt, "result", None)
    if result is None:
        raise Http404("This attempt has no result, so no report.")
    size = request.GET.get("size", "a4").lower()
    if size not in ("a4", "letter"):
        return HttpResponse("The page size is a4 or letter.", status=400, content_type="text/plain")
    stored = result.report_letter if size == "letter" else result.report_a4
    if stored and stored_report_current(attempt, stored.name):
        with stored.open("rb") as handle:
            data = handle.read()
    else:
        data = attempt_report_pdf_now(attempt, page_size="letter" if size == "letter" else "A4")
    response = HttpResponse(data, content_type="application/pdf")
    response["Content-Disposition"] = f'attachment; filename="soe-attempt-{attempt.pk}-{size}.pdf"'
    return response


@login_required
@require_POST
def attempt_comment(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """An instructor's comment on an attempt."""
    attempt = _attempt_or_404(request, attempt_id)
    if not _may_grade(request, attempt):
        raise PermissionDenied("Only the student's instructors may comment on an attempt.")
    form = AttemptCommentForm(request.POST)
    if form.is_valid():
        try:
            services.attempt_comment_add(attempt=attempt, by=request.user, text=form.cleaned_data["text"])
        except ValidationError as error:
            messages.error(request, " ".join(error.messages))
        else:
            messages.success(request, _("Comment added; the report will show it."))
    else:
        messages.error(request, _("The comment was not added:") + " " + " ".join(form.errors.get("text", [])))
    return redirect("assignments:attempt_detail", attempt_id=attempt.pk)


@login_required
@require_GET
def attempt_thickness_map(request: HttpRequest, attempt_id: int) -> FileResponse:
    """The thickness map PNG of an attempt (served only to those who may see the attempt)."""
    attempt = _attempt_or_404(request, attempt_id)
    result = getattr(attempt, "result", None)
    if result is None or not result.thickness_map:
        raise Http404("This attempt has no thickness map.")
    return FileResponse(result.thickness_map.open("rb"), content_type="image/png")


@login_required
@require_POST
def attempt_override(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """Change the final grade, with a required reason (kept with who and when)."""
    attempt = _attempt_or_404(request, attempt_id)
    if not _may_grade(request, attempt):
        raise PermissionDenied("Only the student's instructors may change a grade.")
    result = getattr(attempt, "result", None)
    if result is None:
        raise Http404("This attempt has no result to change.")
    form = GradeOverrideForm(request.POST, result=result)
    if form.is_valid():
        try:
            services.result_override(result=result, by=request.user, passed=form.cleaned_data["passed"],
                                     score=form.cleaned_data["score"], reason=form.cleaned_data["reason"])
        except ValidationError as error:
            messages.error(request, " ".join(error.messages))
        else:
            messages.success(request, _("Grade changed; the change and its reason are recorded."))
            return redirect("assignments:attempt_detail", attempt_id=attempt.pk)
    else:
        messages.error(request, _("The grade was not changed:") + " " + " ".join(
            f"{name}: {' '.join(errors)}" if name != "__all__" else " ".join(errors)
            for name, errors in form.errors.items()))
    return redirect("assignments:attempt_detail", attempt_id=attempt.pk)


@login_required
@require_POST
def attempt_cancel(request: HttpRequest, attempt_id: int) -> HttpResponse:
    """Cancel a launched attempt, with a reason (kept with who and when)."""
    attempt = _attempt_or_404(request, attempt_id)
    if not attempt_cancellable_by(attempt, request.user):
        raise PermissionDenied("Only the student and their instructors may cancel an attempt.")
    form = AttemptCancelForm(request.POST)
    if not form.is_valid():
        messages.error(request, _("The attempt was not cancelled:") + " " + " ".join(form.errors.get("reason", [])))
        return redirect("assignments:attempt_detail", attempt_id=attempt.pk)
    try:
        services.attempt_cancel(attempt=attempt, by=request.user, reason=form.cleaned_data["reason"])
    except ValidationError as error:
        messages.error(request, _("The attempt was not cancelled.") + " " + " ".join(error.messages))
    else:
        if attempt.station:
            messages.success(request, _("Attempt cancelled; %(station)s is free again.") % {"station": attempt.station.name})
        else:
            messages.success(request, _("Attempt cancelled."))
    return redirect("assignments:attempt_detail", attempt_id=attempt.pk)


@login_required
@require_GET
@cache_control(private=True, max_age=3600)
def environment_preview(request: HttpRequest, name: str) -> HttpResponse:
    """The preview image of a built-in environment (for instructors authoring assignments)."""
    if not user_is_instructor(request.user):
        raise PermissionDenied("Environment previews are for instructors.")
    try:
        png = previews.environment_preview_png(name)
    except previews.PreviewUnavailable as error:
        raise Http404(str(error)) from None
    return HttpResponse(png, content_type="image/png")
