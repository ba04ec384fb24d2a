"""Routes of the course pages."""

from django.urls import path

from lms.courses import views
from lms.courses.models import QuestionPool

app_name = "courses"

urlpatterns = [
    path("courses/", views.course_list, name="list"),
    path("courses/<int:course_id>/", views.course_detail, name="detail"),
    path("courses/<int:course_id>/assignments/<int:assignment_id>/", views.assignment_page, name="assignment"),
    path("courses/<int:course_id>/assignments/<int:assignment_id>/launch/", views.assignment_launch, name="launch"),
    path("courses/<int:course_id>/quiz/", views.quiz_take, {"kind": QuestionPool.FINAL.value}, name="quiz"),
    path("courses/<int:course_id>/quiz/practice/", views.quiz_take, {"kind": QuestionPool.PRACTICE.value},
         name="quiz_practice"),
    path("courses/<int:course_id>/roster/", views.course_roster, name="roster"),
    path("organisation/", views.organisation_people, name="organisation"),
]
