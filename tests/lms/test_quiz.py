"""Quiz scoring: the share of questions answered right against the pass mark; incomplete or
foreign answers are refused; the page shows the score and the right answers."""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError
from django.urls import reverse

from lms.courses.models import QuizAttempt
from lms.courses.services import quiz_submit

pytestmark = pytest.mark.django_db


def answers(quiz, right: int) -> dict[int, int]:
    """Answer the first ``right`` questions correctly and the rest wrongly."""
    chosen = {}
    for index, question in enumerate(quiz.questions.all()):
        options = list(question.options.all())
        chosen[question.pk] = next(o for o in options if o.correct == (index < right)).pk
    return chosen


@pytest.mark.parametrize(("right", "score", "passed"), [(4, 100.0, True), (3, 75.0, True), (2, 50.0, False), (0, 0.0, False)])
def test_score_and_pass_mark(world, right, score, passed):
    quiz = world.a.quiz  # 4 questions, pass mark 75 %
    submission = quiz_submit(quiz=quiz, student=world.a.student, answers=answers(quiz, right))
    assert (submission.correct, submission.total, submission.score_pct, submission.passed) == (right, 4, score, passed)


def test_unanswered_and_foreign_answers_are_refused(world):
    quiz = world.a.quiz
    chosen = answers(quiz, 4)
    first = quiz.questions.first()
    with pytest.raises(ValidationError, match="not answered: 1"):
        quiz_submit(quiz=quiz, student=world.a.student, answers={k: v for k, v in chosen.items() if k != first.pk})
    foreign = world.b.quiz.questions.first().options.first().pk
    with pytest.raises(ValidationError, match="question 1 is not one of its options"):
        quiz_submit(quiz=quiz, student=world.a.student, answers={**chosen, first.pk: foreign})
    assert not QuizAttempt.objects.exists()


def test_taking_the_quiz_on_its_page(client, world):
    quiz = world.a.quiz
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[world.a.course.pk])
    page = client.get(url).content.decode()
    assert "4 questions" in page and "You need 75 %" in page
    response = client.post(url, {f"question_{k}": v for k, v in answers(quiz, 2).items()})
    page = response.content.decode()
    assert response.status_code == 200 and "Your score: 50 %" in page and "not passed yet" in page
    response = client.post(url, {f"question_{k}": v for k, v in list(answers(quiz, 4).items())[:3]})
    assert response.status_code == 400 and "Choose one answer." in response.content.decode()
    assert QuizAttempt.objects.filter(student=world.a.student).count() == 1


def test_a_question_needs_exactly_one_correct_option_in_the_admin(client, world):
    question = world.a.quiz.questions.first()
    options = list(question.options.all())
    client.force_login(world.a.instructor)
    data = {"quiz": world.a.quiz.pk, "position": "1", "text": question.text, "explanation": "",
            "options-TOTAL_FORMS": "2", "options-INITIAL_FORMS": "2", "options-MIN_NUM_FORMS": "0",
            "options-MAX_NUM_FORMS": "1000"}
    for index, option in enumerate(options):
        data.update({f"options-{index}-id": option.pk, f"options-{index}-question": question.pk,
                     f"options-{index}-position": str(index + 1), f"options-{index}-text": option.text})
    response = client.post(reverse("admin:courses_question_change", args=[question.pk]), data)
    assert response.status_code == 200 and "Mark exactly one option as correct (0 are marked)" in response.content.decode()
    data["options-0-correct"] = data["options-1-correct"] = "on"
    response = client.post(reverse("admin:courses_question_change", args=[question.pk]), data)
    assert "Mark exactly one option as correct (2 are marked)" in response.content.decode()
    data.pop("options-0-correct")
    response = client.post(reverse("admin:courses_question_change", args=[question.pk]), data)
    assert response.status_code == 302
    assert [o.correct for o in question.options.all()] == [False, True]
