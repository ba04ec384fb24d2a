"""The theory quiz as a training centre runs it: every try gets its own paper, drawn from the
bank and shuffled, stored with the try (a reload shows the same paper, grading uses exactly its
questions, a forged answer is refused); after a try the student sees the score and the topics to
revise, never the answers; final-test tries are limited per course, with a cool-down after a
failed one, enforced on the server; practice draws from its own pool and never counts; every
try is kept for the instructor."""

from __future__ import annotations

import random
import re
from datetime import timedelta

import pytest
from django.core.exceptions import ValidationError
from django.db import IntegrityError, transaction
from django.urls import reverse

from lms.courses.models import Option, Question, QuestionPool, Quiz, QuizAttempt
from lms.courses.selectors import course_progress, quiz_paper
from lms.courses.services import quiz_attempt_start, quiz_attempt_submit

pytestmark = pytest.mark.django_db

FINAL, PRACTICE = QuestionPool.FINAL, QuestionPool.PRACTICE


def bank(course, final: int = 6, practice: int = 3, *, per_paper: int | None = 4,
         topics: tuple[str, ...] = ("Distance", "Angle", "Rebound")) -> Quiz:
    """Give ``course`` a quiz of ``final`` + ``practice`` questions with four options each, whose
    texts say which is right (``RIGHT-3``) so that a page giving an answer away is seen."""
    quiz = Quiz.objects.create(title="Bank", organisation=course.organisation, pass_mark_pct=75,
                               final_question_count=per_paper)
    for number in range(1, final + practice + 1):
        pool = FINAL if number <= final else PRACTICE
        question = Question.objects.create(quiz=quiz, position=number, text=f"QUESTION-{number}?",
                                           topic=topics[number % len(topics)], pool=pool,
                                           explanation=f"EXPLANATION-{number}")
        Option.objects.bulk_create([Option(question=question, position=1, text=f"RIGHT-{number}", correct=True)] + [
            Option(question=question, position=p, text=f"WRONG-{number}-{p}") for p in range(2, 5)])
    course.quiz = quiz
    course.save()
    return quiz


def chosen(attempt: QuizAttempt, right: int) -> dict[int, int]:
    """Answers to ``attempt``'s paper: the first ``right`` questions right, the others wrong."""
    answers = {}
    for index, entry in enumerate(quiz_paper(attempt)):
        answers[entry.question.pk] = next(o for o in entry.options if o.correct == (index < right)).pk
    return answers


def post_answers(attempt: QuizAttempt, answers: dict[int, int]) -> dict[str, object]:
    return {"action": "submit", "paper": attempt.pk, **{f"question_{q}": o for q, o in answers.items()}}


def take(course, student, right: int, kind: QuestionPool = FINAL) -> QuizAttempt:
    attempt = quiz_attempt_start(course=course, student=student, kind=kind)
    return quiz_attempt_submit(attempt=attempt, student=student, answers=chosen(attempt, right))


def cool_down_passes(attempt: QuizAttempt) -> None:
    """Move ``attempt``'s submission back beyond its course's cool-down."""
    hours = attempt.course.quiz_cooldown_hours + 1
    QuizAttempt.objects.filter(pk=attempt.pk).update(submitted_at=attempt.submitted_at - timedelta(hours=hours))


@pytest.mark.parametrize(("right", "score", "passed"), [(4, 100.0, True), (3, 75.0, True), (2, 50.0, False), (0, 0.0, False)])
def test_score_and_pass_mark(world, right, score, passed):
    course = world.a.course  # its quiz: 4 questions, pass mark 75 %
    submission = take(course, world.a.student, right)
    assert (submission.correct, submission.total, submission.score_pct, submission.passed) == (right, 4, score, passed)


def test_each_try_draws_its_own_paper_from_the_final_pool_in_its_own_order(world):
    course = world.a.course
    quiz = bank(course, final=8, practice=4, per_paper=5)
    course.quiz_max_tries, course.quiz_cooldown_hours = 50, 0
    course.save()
    final_ids = set(quiz.questions.filter(pool=FINAL).values_list("pk", flat=True))
    papers = []
    for seed in range(6):
        attempt = quiz_attempt_start(course=course, student=world.a.student, kind=FINAL, rng=random.Random(seed))
        questions = [entry["question"] for entry in attempt.paper]
        assert len(questions) == len(set(questions)) == 5 and set(questions) <= final_ids
        for entry in attempt.paper:
            assert sorted(entry["options"]) == sorted(Option.objects.filter(question=entry["question"])
                                                      .values_list("pk", flat=True))
        papers.append(attempt.paper)
        quiz_attempt_submit(attempt=attempt, student=world.a.student, answers=chosen(attempt, 0))
    assert len({tuple(entry["question"] for entry in paper) for paper in papers}) > 1  # other questions, other order
    first_options = [tuple(entry["options"]) for paper in papers for entry in paper]
    assert any(options[0] != min(options) for options in first_options)  # the right one is not always first


def test_a_paper_asks_every_topic_before_any_twice(world):
    course = world.a.course
    quiz = bank(course, final=6, practice=0, per_paper=3)
    Question.objects.filter(quiz=quiz).update(topic="Rebound")
    first, second = quiz.questions.order_by("pk")[:2]
    Question.objects.filter(pk=first.pk).update(topic="Distance")
    Question.objects.filter(pk=second.pk).update(topic="Safety")
    for seed in range(10):
        attempt = quiz_attempt_start(course=course, student=world.a.student, kind=FINAL, rng=random.Random(seed))
        topics = sorted(Question.objects.get(pk=entry["question"]).topic for entry in attempt.paper)
        assert topics == ["Distance", "Rebound", "Safety"]
        attempt.delete()


def test_a_reload_shows_the_same_paper_and_grading_uses_it(client, world):
    course = world.a.course
    bank(course, final=8, practice=0, per_paper=4)
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    page = client.get(url).content.decode()
    assert "Start the final test" in page and "QUESTION-" not in page  # nothing drawn before Start
    assert client.post(url, {"action": "start"}).status_code == 302
    attempt = QuizAttempt.objects.get(student=world.a.student)
    shown = re.findall(r"QUESTION-\d+", client.get(url).content.decode())
    assert shown == re.findall(r"QUESTION-\d+", client.get(url).content.decode())
    assert shown == [f"QUESTION-{Question.objects.get(pk=e['question']).position}" for e in attempt.paper]
    assert client.post(url, {"action": "start"}).status_code == 302  # starting again keeps the paper
    assert QuizAttempt.objects.get(student=world.a.student).paper == attempt.paper

    response = client.post(url, post_answers(attempt, chosen(attempt, 4)))
    assert response.status_code == 302
    attempt.refresh_from_db()
    assert attempt.score_pct == 100.0 and set(attempt.answers) == {str(e["question"]) for e in attempt.paper}


def test_a_forged_answer_is_refused_and_changes_nothing(client, world):
    course = world.a.course
    quiz = bank(course, final=8, practice=2, per_paper=4)
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    client.post(url, {"action": "start"})
    attempt = QuizAttempt.objects.get(student=world.a.student)
    answers = chosen(attempt, 4)
    on_paper = {entry["question"] for entry in attempt.paper}
    off_paper = quiz.questions.exclude(pk__in=on_paper).filter(pool=FINAL).first()
    practice = quiz.questions.filter(pool=PRACTICE).first()
    first, second = list(answers)[:2]

    for extra in (off_paper, practice):
        forged = {**post_answers(attempt, answers), f"question_{extra.pk}": extra.options.get(correct=True).pk}
        response = client.post(url, forged)
        assert response.status_code == 400
        assert "not on your paper; nothing was recorded" in response.content.decode()
    response = client.post(url, post_answers(attempt, {**answers, first: answers[second]}))  # another question's option
    assert response.status_code == 400 and "not one of this question&#x27;s answers" in response.content.decode()
    response = client.post(url, post_answers(attempt, {first: answers[first]}))
    assert response.status_code == 400 and "Choose one answer." in response.content.decode()
    attempt.refresh_from_db()
    assert attempt.submitted_at is None and attempt.answers == {}

    # The service refuses the same without the form.
    number_one = quiz_paper(attempt)[0].question.pk
    with pytest.raises(ValidationError, match="not on your paper"):
        quiz_attempt_submit(attempt=attempt, student=world.a.student,
                            answers={**answers, off_paper.pk: off_paper.options.first().pk})
    with pytest.raises(ValidationError, match="question 1 is not one of its options"):
        quiz_attempt_submit(attempt=attempt, student=world.a.student,
                            answers={**answers, number_one: world.b.quiz.questions.first().options.first().pk})
    with pytest.raises(ValidationError, match="not answered: 1"):
        quiz_attempt_submit(attempt=attempt, student=world.a.student,
                            answers={k: v for k, v in answers.items() if k != number_one})
    with pytest.raises(ValidationError, match="not yours"):
        quiz_attempt_submit(attempt=attempt, student=world.b.student, answers=answers)
    attempt.refresh_from_db()
    assert attempt.submitted_at is None and not QuizAttempt.objects.filter(submitted_at__isnull=False).exists()


def test_after_a_failed_try_the_page_names_topics_to_revise_never_the_answers(client, world):
    course = world.a.course
    bank(course, final=4, practice=0, per_paper=None)
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    client.post(url, {"action": "start"})
    attempt = QuizAttempt.objects.get(student=world.a.student)
    paper = quiz_paper(attempt)
    response = client.post(url, post_answers(attempt, chosen(attempt, 2)), follow=True)
    page = response.content.decode()
    assert "Your last score: 50 %" in page and "not passed" in page and "Topics to revise" in page
    for entry in paper[2:]:
        assert entry.question.topic in page
    for word in ("RIGHT-", "EXPLANATION-", "QUESTION-", "correct answer", "✔"):
        assert word not in page
    attempt.refresh_from_db()
    assert attempt.topics_missed == sorted(
        ({"topic": t, "wrong": sum(1 for e in paper[2:] if e.question.topic == t),
          "asked": sum(1 for e in paper if e.question.topic == t)}
         for t in {e.question.topic for e in paper[2:]}), key=lambda m: (-m["wrong"], m["topic"]))


def test_final_test_tries_are_limited_with_a_cool_down_on_the_server(client, world):
    course = world.a.course
    bank(course, final=6, practice=0, per_paper=4)
    course.quiz_max_tries, course.quiz_cooldown_hours = 2, 24
    course.save()
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    page = client.get(url).content.decode()
    assert "0 of 2 used; <strong>2 left</strong>" in page and "24 h after a failed try" in page

    first = take(course, world.a.student, right=1)
    page = client.get(url).content.decode()
    assert "1 of 2 used; <strong>1 left</strong>" in page and "possible from" in page
    assert "Start the final test</button>" not in page
    response = client.post(url, {"action": "start"})
    assert response.status_code == 403 and "Your next try of the final test is possible from" in response.content.decode()
    forged = post_answers(first, chosen(first, 4))
    response = client.post(url, forged)  # answering the old paper again during the cool-down
    assert response.status_code == 403 and "Your next try of the final test is possible from" in response.content.decode()
    with pytest.raises(ValidationError, match="possible from"):
        quiz_attempt_start(course=course, student=world.a.student, kind=FINAL)
    assert QuizAttempt.objects.filter(student=world.a.student).count() == 1
    detail = client.get(reverse("courses:detail", args=[course.pk])).content.decode()
    assert "1 of 2 tries left; next try possible from" in detail

    cool_down_passes(first)
    assert "Start the final test</button>" in client.get(url).content.decode()
    second = take(course, world.a.student, right=2)
    cool_down_passes(second)
    response = client.post(url, {"action": "start"})
    assert response.status_code == 403 and "You have used all 2 tries of the final test" in response.content.decode()
    assert "2 of 2 used; <strong>0 left</strong>" in response.content.decode()
    assert QuizAttempt.objects.filter(student=world.a.student).count() == 2
    assert not course_progress(course, world.a.student).quiz_passed

    course.quiz_max_tries = 3  # the instructor allows one more, in the admin
    course.save()
    assert take(course, world.a.student, right=4).passed
    response = client.post(url, {"action": "start"})
    assert response.status_code == 403 and "You have passed the final test" in response.content.decode()


def test_no_cool_down_after_a_pass_or_when_set_to_zero(world):
    course = world.a.course
    course.quiz_cooldown_hours = 0
    course.save()
    take(course, world.a.student, right=0)
    take(course, world.a.student, right=3)
    assert course_progress(course, world.a.student).quiz_passed


def test_practice_draws_from_its_own_pool_and_never_counts(client, world):
    course = world.a.course
    quiz = bank(course, final=5, practice=3, per_paper=None)
    practice_ids = set(quiz.questions.filter(pool=PRACTICE).values_list("pk", flat=True))
    for _ in range(3):  # unlimited, no cool-down
        attempt = quiz_attempt_start(course=course, student=world.a.student, kind=PRACTICE)
        assert {entry["question"] for entry in attempt.paper} == practice_ids
        quiz_attempt_submit(attempt=attempt, student=world.a.student, answers=chosen(attempt, 3))
    progress = course_progress(course, world.a.student)
    assert progress.quiz_best_pct is None and not progress.quiz_passed and progress.quiz_tries_used == 0
    final = quiz_attempt_start(course=course, student=world.a.student, kind=FINAL)
    assert not {entry["question"] for entry in final.paper} & practice_ids and len(final.paper) == 5

    client.force_login(world.a.student)
    page = client.get(reverse("courses:quiz_practice", args=[course.pk])).content.decode()
    assert "never on the final test" in page and "Your practice tests" in page and "RIGHT-" not in page
    assert "Practise" in client.get(reverse("courses:detail", args=[course.pk])).content.decode()


def test_one_open_paper_per_student_course_and_kind(world):
    course = world.a.course
    first = quiz_attempt_start(course=course, student=world.a.student, kind=FINAL)
    assert quiz_attempt_start(course=course, student=world.a.student, kind=FINAL) == first
    with pytest.raises(IntegrityError), transaction.atomic():
        QuizAttempt.objects.create(quiz=course.quiz, course=course, student=world.a.student, kind=FINAL,
                                   paper=first.paper, total=first.total)
    with pytest.raises(IntegrityError), transaction.atomic():
        QuizAttempt.objects.filter(pk=first.pk).update(score_pct=50.0)  # graded but not submitted


def test_a_submitted_paper_cannot_be_submitted_again(client, world):
    course = world.a.course
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    client.post(url, {"action": "start"})
    attempt = QuizAttempt.objects.get()
    assert client.post(url, post_answers(attempt, chosen(attempt, 4))).status_code == 302
    response = client.post(url, post_answers(attempt, chosen(attempt, 0)))
    assert response.status_code == 403 and "You have passed the final test" in response.content.decode()
    course.quiz_min_score_pct = 100
    course.save()
    attempt.refresh_from_db()
    with pytest.raises(ValidationError, match="submitted already"):
        quiz_attempt_submit(attempt=attempt, student=world.a.student, answers=chosen(attempt, 4))
    assert QuizAttempt.objects.get().score_pct == 100.0


def test_a_paper_the_bank_no_longer_matches_is_withdrawn_not_counted(client, world):
    course = world.a.course
    client.force_login(world.a.student)
    url = reverse("courses:quiz", args=[course.pk])
    client.post(url, {"action": "start"})
    attempt = QuizAttempt.objects.get()
    answers = chosen(attempt, 4)
    Question.objects.filter(pk=attempt.paper[0]["question"]).delete()  # the instructor edits the bank
    response = client.post(url, post_answers(attempt, answers))
    assert response.status_code == 400 and "has been changed since your paper was drawn" in response.content.decode()
    assert client.post(url, {"action": "start"}).status_code == 302
    fresh = QuizAttempt.objects.get()
    assert fresh.pk != attempt.pk and len(fresh.paper) == 3 and fresh.submitted_at is None


def test_every_try_is_kept_for_the_instructor(client, world):
    course = world.a.course
    course.quiz_cooldown_hours = 0
    course.save()
    practice = Question.objects.create(quiz=course.quiz, text="Practice?", topic="Rebound", pool=PRACTICE)
    Option.objects.create(question=practice, text="yes", correct=True)
    Option.objects.create(question=practice, text="no")
    failed = take(course, world.a.student, right=1)
    take(course, world.a.student, right=4)
    quiz_attempt_start(course=course, student=world.a.student, kind=PRACTICE)  # drawn, not submitted
    assert QuizAttempt.objects.filter(student=world.a.student).count() == 3

    client.force_login(world.a.instructor)
    page = client.get(reverse("courses:roster", args=[course.pk])).content.decode()
    tries = page[page.index("Quiz tries"):page.index("Recent attempts")]
    assert tries.count("Stu DentA") == 3 and "open, not submitted" in tries and "practice" in tries
    assert "25 % (1/4)" in tries and "100 % (4/4)" in tries and "General (3/4)" in tries
    assert failed.submitted_at.strftime("%Y-%m-%d %H:%M") in tries
    assert "2 of 3" in page  # final tries used, of the course's limit

    page = client.get(reverse("admin:courses_quiz_change", args=[course.quiz.pk])).content.decode()
    assert "tries (newest first)" in page.lower() and "25 % (1/4)" in page and "General (3/4)" in page


def test_on_a_shared_quiz_an_instructor_sees_only_their_students_tries(client, world):
    from lms.courses.services import enrollment_create
    from tests.lms.factories import course as make_course
    from tests.lms.factories import quiz as make_quiz

    catalogue = make_course("Shared", None, [], make_quiz("Shared theory", None))
    for company in (world.a, world.b):
        enrollment_create(course=catalogue, student=company.student)
    take(catalogue, world.a.student, right=1)
    take(catalogue, world.b.student, right=2)
    client.force_login(world.a.instructor)
    page = client.get(reverse("courses:roster", args=[catalogue.pk])).content.decode()
    assert "25 % (1/4)" in page and "50 % (2/4)" not in page and "DentB" not in page
    page = client.get(reverse("admin:courses_quiz_change", args=[catalogue.quiz.pk])).content.decode()
    assert "student_a" in page and "student_b" not in page and "50 % (2/4)" not in page


def test_a_question_needs_exactly_one_correct_option_in_the_admin(client, world):
    question = world.a.quiz.questions.first()
    options = list(question.options.all())
    client.force_login(world.a.instructor)
    data = {"quiz": world.a.quiz.pk, "position": "1", "text": question.text, "topic": "Rebound", "pool": "final",
            "explanation": "", "options-TOTAL_FORMS": "2", "options-INITIAL_FORMS": "2",
            "options-MIN_NUM_FORMS": "0", "options-MAX_NUM_FORMS": "1000"}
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
    question.refresh_from_db()
    assert (question.topic, question.pool) == ("Rebound", FINAL)


def test_the_retake_rules_are_set_on_the_course_in_the_admin(client, world):
    client.force_login(world.a.instructor)
    page = client.get(reverse("admin:courses_course_change", args=[world.a.course.pk])).content.decode()
    assert 'name="quiz_max_tries" value="3"' in page and 'name="quiz_cooldown_hours" value="24"' in page
    page = client.get(reverse("admin:courses_quiz_change", args=[world.a.quiz.pk])).content.decode()
    assert 'name="final_question_count"' in page and 'name="practice_question_count"' in page
