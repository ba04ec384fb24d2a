"""Assignments: scenarios, requirements, ending conditions, attempts and grading.

The rules themselves are evaluated by :mod:`simulator.rules` (pure Python), so the station
judges an attempt live with exactly the code the LMS grades it with.
"""
