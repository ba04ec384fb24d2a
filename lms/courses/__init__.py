"""Courses: ordered assignments, a theory quiz and pass rules; enrolments and progress."""
