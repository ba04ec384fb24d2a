"""Each assignment of the built-in course, installed in the LMS and run headless: the autopilot
passes it and the sloppy autopilot fails it; the LMS grades the final statistics the same way
the session judged them.

The sessions run on the built-in ``drift`` rebuilt at a coarser vertex spacing (TEST_SPACING_M,
the same recipe otherwise) so that the 2 x 14 runs take minutes, not an hour.
"""

from __future__ import annotations

import pytest

from assignments import builtin_course, services
from lms.accounts.models import Role
from lms.accounts.services import organisation_create, user_create
from lms.courses.services import builtin_course_install

pytestmark = [pytest.mark.slow, pytest.mark.django_db]

TEST_SPACING_M = 0.08


@pytest.fixture(scope="module")
def drift():
    from simulator.environment import builtin

    return builtin.environment(builtin_course.ENVIRONMENT, spacing=TEST_SPACING_M)


@pytest.fixture
def installed(settings, tmp_path):
    settings.MEDIA_ROOT = tmp_path / "media"
    course = builtin_course_install()
    student = user_create(username="trainee", organisation=organisation_create(name="Trainees"), role=Role.STUDENT)
    return {item.assignment.builtin_key: item.assignment for item in course.items.select_related("assignment")}, student


def run_headless(spec, version, drift, *, sloppy: bool):
    """Run the frozen scenario of ``version`` to its end; the session."""
    from simulator import operators
    from simulator.session import Session

    session = Session(version.to_scenario(), 0, environment=drift)
    limit = round(version.to_scenario().time_limit_s / session.dt) + 2
    with session:
        operators.drive(session, builtin_course.demonstrator(spec, sloppy=sloppy), max_steps=limit)
    return session


@pytest.mark.parametrize("spec", builtin_course.ASSIGNMENTS, ids=[spec.key for spec in builtin_course.ASSIGNMENTS])
def test_the_autopilot_passes_and_the_sloppy_autopilot_fails(spec, drift, installed):
    assignments, student = installed
    assignment = assignments[spec.key]
    outcomes = {}
    for sloppy in (False, True):
        attempt = services.attempt_launch(student=student, assignment=assignment, seed=0)
        session = run_headless(spec, attempt.version, drift, sloppy=sloppy)
        assert session.ended, f"{spec.key}: the session did not end"
        result = services.attempt_finish(attempt=attempt, stats=session.snapshot())
        judged = {r.requirement.describe(): r.state.value for r in session.evaluation.requirements}
        assert result.passed == session.evaluation.passed, (spec.key, judged, result.outcomes)
        outcomes[sloppy] = (result.passed, judged, session.evaluation.reason)
    assert outcomes[False][0], f"{spec.key}: the autopilot failed: {outcomes[False]}"
    assert not outcomes[True][0], f"{spec.key}: the sloppy autopilot passed: {outcomes[True]}"
