"""The admin where instructors author courses and quizzes and enrol students.

Courses list their assignments inline, in order, with the passes each needs. Actions publish and
unpublish; a course's page links to the CSV enrolment: the file is previewed row by row (enrol,
create an account, or refuse, and why), and only the confirmation of that preview writes.
Scoping as everywhere (``lms.accounts.scoped_admin``): the organisations an instructor teaches,
plus the shared catalogue read-only.
"""

from __future__ import annotations

from django.contrib import admin, messages
from django.core.exceptions import ValidationError
from django.db.models import Count, Q, QuerySet
from django.http import Http404, HttpRequest, HttpResponse
from django.shortcuts import render
from django.urls import path, reverse
from django.utils.html import format_html

from lms.accounts.scoped_admin import ScopedAdmin, ScopedInlineMixin
from lms.accounts.selectors import students_taught_by, students_visible_to
from lms.courses import selectors, services
from lms.courses.admin_tries import QuizAttemptInline
from lms.courses.forms import EnrolmentCsvConfirmForm, EnrolmentCsvForm, OptionFormSet
from lms.courses.models import Course, CourseAssignment, Enrollment, Option, Question, Quiz


class CourseAssignmentInline(ScopedInlineMixin, admin.TabularInline):
    model = CourseAssignment
    extra = 1
    fields = ["position", "assignment", "required", "passes_required"]


@admin.register(Course)
class CourseAdmin(ScopedAdmin):
    organisation_field = "organisation"
    list_display = ["title", "organisation", "published", "assignment_count", "enrolled", "pages"]
    list_filter = ["published", "organisation"]
    search_fields = ["title"]
    actions = ["publish", "unpublish"]
    inlines = [CourseAssignmentInline]
    fields = ["title", "organisation", "description", "quiz", "quiz_min_score_pct", "quiz_max_tries",
              "quiz_cooldown_hours", "certificate_validity_months", "published"]

    def visible(self, request: HttpRequest) -> QuerySet:
        return selectors.courses_taught_by(request.user)

    def editable(self, request: HttpRequest) -> QuerySet:
        return selectors.courses_editable_by(request.user)

    @admin.display(description="assignments", ordering="_items")
    def assignment_count(self, obj: Course) -> int:
        return obj._items

    def get_queryset(self, request: HttpRequest) -> QuerySet:
        yours = Q(enrollments__student__in=students_visible_to(request.user))
        return super().get_queryset(request).annotate(
            _enrolled=Count("enrollments", filter=yours, distinct=True),
            _items=Count("items", distinct=True)).order_by(*Course._meta.ordering)  # grouped: no default order

    @admin.display(description="enrolled (yours)", ordering="_enrolled")
    def enrolled(self, obj: Course) -> int:
        return obj._enrolled

    @admin.display(description="")
    def pages(self, obj: Course) -> str:
        return format_html('<a href="{}">Roster</a> · <a href="{}">Enrol from CSV</a>',
                           reverse("courses:roster", args=[obj.pk]),
                           reverse("admin:courses_course_enrol_csv", args=[obj.pk]))

    def get_urls(self):
        return [path("<int:course_id>/enrol-csv/", self.admin_site.admin_view(self.enrol_csv_view),
                     name="courses_course_enrol_csv"), *super().get_urls()]

    def enrol_csv_view(self, request: HttpRequest, course_id: int) -> HttpResponse:
        """Upload a CSV of students and see what each row would do (nothing is written); confirm
        that preview to carry it out, and see the report with the new accounts' passwords."""
        course = self.visible(request).filter(pk=course_id).first()
        if course is None or not self._allowed(request):
            raise Http404("No such course.")
        organisations = self.taught_organisations(request)
        confirming = request.method == "POST" and "confirm" in request.POST
        uploading = request.method == "POST" and not confirming
        only = organisations.first() if organisations.count() == 1 else None
        form = EnrolmentCsvForm(request.POST if uploading else None, request.FILES if uploading else None,
                                organisations=organisations, initial={"organisation": only})
        plan = report = None
        if confirming:
            plan, report = self._enrol_csv_confirm(request, course, organisations)
        elif uploading and form.is_valid():
            organisation, data = form.cleaned_data["organisation"], form.cleaned_data["file"].read()
            try:
                plan = services.enrollment_csv_plan(course=course, organisation=organisation, data=data)
            except ValidationError as error:
                form.add_error("file", error)
            else:
                # The file waits in the user's session for the confirmation, which plans it again
                # and goes ahead only if that plan is still the one shown.
                request.session[self._pending_key(course)] = {
                    "organisation": organisation.pk, "csv": data.decode("utf-8-sig"), "digest": plan.digest}
        context = {**self.admin_site.each_context(request), "opts": self.model._meta, "course": course,
                   "form": form, "plan": plan, "report": report,
                   "organisation": organisations.filter(pk=plan.organisation_id).first() if plan else None,
                   "confirm": EnrolmentCsvConfirmForm(initial={"plan": plan.digest}) if plan else None,
                   "title": f"Enrol students in {course}"}
        return render(request, "admin/courses/course/enrol_csv.html", context)

    @staticmethod
    def _pending_key(course: Course) -> str:
        return f"enrol_csv:{course.pk}"

    def _enrol_csv_confirm(self, request: HttpRequest, course: Course, organisations: QuerySet
                           ) -> tuple[services.EnrolmentPlan | None, services.EnrolmentReport | None]:
        """Carry out the plan previewed for ``course``: (a new plan to confirm, None) if it changed
        meanwhile, (None, the report) once done, (None, None) with a message if there is none."""
        key = self._pending_key(course)
        pending, confirm = request.session.get(key), EnrolmentCsvConfirmForm(request.POST)
        organisation = organisations.filter(pk=pending["organisation"]).first() if pending else None
        if organisation is None or not confirm.is_valid() or confirm.cleaned_data["plan"] != pending["digest"]:
            self.message_user(request, "That preview is no longer the current one: upload the file again.",
                              messages.ERROR)
            return None, None
        try:
            report = services.enrollment_csv_apply(course=course, organisation=organisation,
                                                   data=pending["csv"].encode(), digest=pending["digest"],
                                                   by=request.user)
        except services.EnrolmentPlanChanged as changed:
            request.session[key] = {**pending, "digest": changed.plan.digest}
            self.message_user(request, changed.messages[0], messages.WARNING)
            return changed.plan, None
        except ValidationError as error:
            self.message_user(request, " ".join(error.messages), messages.ERROR)
            return None, None
        del request.session[key]
        return None, report

    @admin.action(description="Publish the selected courses", permissions=["change"])
    def publish(self, request: HttpRequest, queryset: QuerySet) -> None:
        count = queryset.update(published=True)
        self.message_user(request, f"Published {count} course(s).")

    @admin.action(description="Unpublish the selected courses", permissions=["change"])
    def unpublish(self, request: HttpRequest, queryset: QuerySet) -> None:
        count = queryset.update(published=False)
        self.message_user(request, f"Unpublished {count} course(s).", messages.INFO)


@admin.register(Enrollment)
class EnrollmentAdmin(ScopedAdmin):
    """Enrolments of the students one teaches; who enrolled them is recorded, never chosen."""

    list_display = ["student", "course", "enrolled_at", "enrolled_by"]
    list_filter = ["course"]
    search_fields = ["student__username", "student__last_name"]
    fields = ["course", "student", "enrolled_by", "enrolled_at"]
    readonly_fields = ["enrolled_by", "enrolled_at"]
    choices = {"student": students_taught_by}

    def get_fields(self, request: HttpRequest, obj: Enrollment | None = None) -> list[str]:
        return self.fields if obj is not None else ["course", "student"]

    def visible(self, request: HttpRequest) -> QuerySet:
        return (Enrollment.objects.filter(student__in=students_visible_to(request.user),
                                          course__in=selectors.courses_taught_by(request.user))
                .select_related("student", "course", "enrolled_by"))

    def editable(self, request: HttpRequest) -> QuerySet:
        # Students seen as a company admin are not the instructor's to enrol or unenrol.
        return Enrollment.objects.filter(student__in=students_taught_by(request.user),
                                         course__in=selectors.courses_taught_by(request.user))

    def save_model(self, request: HttpRequest, obj: Enrollment, form, change: bool) -> None:
        if not change:
            obj.enrolled_by = request.user
        super().save_model(request, obj, form, change)


class QuestionInline(ScopedInlineMixin, admin.TabularInline):
    model = Question
    extra = 0
    fields = ["position", "text", "topic", "pool"]
    show_change_link = True


@admin.register(Quiz)
class QuizAdmin(ScopedAdmin):
    organisation_field = "organisation"
    list_display = ["title", "organisation", "pass_mark_pct", "question_count"]
    search_fields = ["title"]
    inlines = [QuestionInline, QuizAttemptInline]
    fields = ["title", "organisation", "description", "pass_mark_pct", "final_question_count",
              "practice_question_count"]

    def visible(self, request: HttpRequest) -> QuerySet:
        return selectors.quizzes_taught_by(request.user)

    def editable(self, request: HttpRequest) -> QuerySet:
        return selectors.quizzes_editable_by(request.user)

    @admin.display(description="questions")
    def question_count(self, obj: Quiz) -> int:
        return obj.questions.count()


class OptionInline(ScopedInlineMixin, admin.TabularInline):
    model = Option
    formset = OptionFormSet
    extra = 4
    fields = ["position", "text", "correct"]


@admin.register(Question)
class QuestionAdmin(ScopedAdmin):
    list_display = ["__str__", "quiz", "position"]
    list_filter = ["quiz"]
    inlines = [OptionInline]
    fields = ["quiz", "position", "text", "topic", "pool", "explanation"]
    choices = {"quiz": selectors.quizzes_editable_by}  # not the catalogue's, which is read-only

    def visible(self, request: HttpRequest) -> QuerySet:
        return Question.objects.filter(quiz__in=selectors.quizzes_taught_by(request.user)).select_related("quiz")

    def editable(self, request: HttpRequest) -> QuerySet:
        return Question.objects.filter(quiz__in=selectors.quizzes_editable_by(request.user))

    def has_module_permission(self, request: HttpRequest) -> bool:
        return False  # reached from its quiz
