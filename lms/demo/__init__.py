"""Demo data: ``manage.py demo_data`` builds a company, its people, a station and the built-in
course on top of the other apps (no models of its own)."""
