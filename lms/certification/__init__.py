"""Certification: certificates earned by completing a course, and their public verification."""
