"""Assignments: scenarios, requirements, ending conditions, attempts and grading.

``assignments.rules`` is pure Python (no Django import): the station evaluates the same rules.
"""
