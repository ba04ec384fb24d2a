"""``manage.py install_builtin_course``: install or update "Shotcrete nozzleman — basic"."""

from django.core.management.base import BaseCommand

from lms.courses.services import builtin_course_install


class Command(BaseCommand):
    help = 'Install or update the built-in course "Shotcrete nozzleman — basic" (idempotent).'

    def handle(self, *args, **options) -> None:
        course = builtin_course_install()
        quiz = course.quiz
        self.stdout.write(f"{course.title}: {course.items.count()} assignments, "
                          f"quiz of {quiz.questions.count()} questions ({quiz.pass_mark_pct} % to pass)")
