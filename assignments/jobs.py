"""The attempts' jobs: verify an uploaded attempt by replaying it, render its report."""

from __future__ import annotations

from django.utils.translation import gettext_lazy

from assignments.report import attempt_report_render
from assignments.verification import attempt_verify
from lms.jobs.registry import JobContext, JobFailed, job_kind


def _attempt_id(subject: str) -> int:
    kind, _, number = subject.partition(":")
    if kind != "attempt" or not number.isdigit():
        raise JobFailed(f"“{subject}” does not name an attempt.")
    return int(number)


@job_kind("attempt.verify", title=gettext_lazy("Verify the attempt by replaying its session"))
def verify_attempt(context: JobContext) -> dict | None:
    """Replay the attempt's session log and record verified or rejected (once)."""
    verification = attempt_verify(attempt_id=_attempt_id(context.subject), progress=context.progress)
    if verification is None:
        return {"verified": None, "why": "the attempt has no finished result to verify"}
    return {"verified": verification.verified, "replay_s": round(verification.replay_s, 2),
            "differences": len(verification.differences)}


@job_kind("attempt.report", title=gettext_lazy("Render the attempt report"))
def render_report(context: JobContext) -> dict | None:
    """Render the attempt report PDFs (A4 and US Letter) and store them with the result."""
    context.progress(0.1, "rendering the report")
    result = attempt_report_render(attempt_id=_attempt_id(context.subject))
    return {"rendered": result is not None}
