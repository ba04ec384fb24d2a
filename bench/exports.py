"""Records exports at scale: CSV, JSON and a ZIP of certificate PDFs of 2 000 certificates.

Builds a fresh SQLite database in a temporary folder (``SOE_DATA_DIR``, migrated), creates one
organisation with ``--certificates`` certificates (bulk-created: holders with å ä ö in their
names, two passed assignments each with key figures), then writes each export to a file through
``lms.records.exports.export_write`` on ``records_for(SYSTEM, ...)`` — what
``manage.py export_records`` does — and times it. The ZIP export runs in a subprocess of its
own, which reports its peak resident set size (``ru_maxrss``) and its size before the export
began, so the figure is that of the export alone, not of building the data.

Prints each figure and, as its last line, a JSON object with ``certificates``,
``zip_peak_rss_mb`` (the issue asks ≤ 300), ``zip_baseline_rss_mb``, ``zip_s``, ``csv_s``,
``json_s``, ``zip_bytes``, ``csv_bytes``, ``json_bytes``.

    python bench/exports.py [--certificates 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FIRST = ["Åsa", "Björn", "Märta", "Örjan", "Kalle", "Lena", "Jörg", "Ängla", "Tove", "Per"]
LAST = ["Öberg", "Ärlig", "Åström", "Lindqvist", "Nyström", "Håkansson", "Söderlund", "Berg"]


def _setup(data_dir: Path) -> None:
    os.environ.update({"DJANGO_SETTINGS_MODULE": "lms.settings", "DEBUG": "1", "SOE_DATA_DIR": str(data_dir)})
    os.environ.pop("DATABASE_URL", None)
    os.environ.pop("REDIS_URL", None)
    import django

    django.setup()


def _export(export_format: str, out: Path) -> tuple[float, int]:
    from lms.records.exports import export_write
    from lms.records.selectors import SYSTEM, RecordFilter, records_for

    started = time.perf_counter()
    with out.open("wb") as destination:
        written = export_write(export_format, records_for(SYSTEM, RecordFilter()), destination)
    return time.perf_counter() - started, written


def build(count: int) -> None:
    """One organisation, one course, ``count`` holders each with one certificate."""
    from datetime import timedelta

    from django.contrib.auth import get_user_model
    from django.contrib.auth.hashers import make_password
    from django.utils import timezone

    from lms.accounts.models import Membership, Organisation, Role
    from lms.certification.codes import code_new
    from lms.certification.models import Certificate
    from lms.courses.models import Course

    organisation = Organisation.objects.create(name="Bench Tunnelling AB", slug="bench-tunnelling")
    course = Course.objects.create(title="Sprutbetong grundkurs", organisation=organisation, published=True)
    User = get_user_model()
    password = make_password(None)
    users = User.objects.bulk_create(
        User(username=f"person{n:05d}", first_name=FIRST[n % len(FIRST)], last_name=LAST[n % len(LAST)],
             password=password) for n in range(count))
    Membership.objects.bulk_create(Membership(user=user, organisation=organisation, role=Role.STUDENT)
                                   for user in users)
    now = timezone.now()
    Certificate.objects.bulk_create(
        Certificate(holder=user, organisation=organisation, course=course, course_title=course.title,
                    course_version="v1a2b3c4d", issued_at=now - timedelta(days=n % 700),
                    valid_until=(now - timedelta(days=n % 700)).date() + timedelta(days=730), code=code_new(),
                    passed=[{"assignment": "Vägg: tjocklekskontroll", "assignment_id": 1, "version": 3,
                             "attempt_id": 10_000 + n, "score": 80.0 + n % 20,
                             "key_figures": {"adhesion_ratio": 0.86, "coverage_ratio": 0.95}},
                            {"assignment": "Fyllning av överberg", "assignment_id": 2, "version": 1,
                             "attempt_id": 20_000 + n, "score": 90.0,
                             "key_figures": {"adhesion_ratio": 0.9, "thickness_mean_mm": 55.0}}])
        for n, user in enumerate(users))


def zip_child(data_dir: Path, out: Path) -> None:
    """The ZIP export alone, in this process: prints its seconds and RSS figures as JSON."""
    _setup(data_dir)
    baseline = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    seconds, written = _export("zip", out)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # kB on Linux
    print(json.dumps({"zip_s": seconds, "zip_bytes": written, "zip_peak_rss_mb": peak / 1024,
                      "zip_baseline_rss_mb": baseline / 1024}))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--certificates", type=int, default=2000)
    parser.add_argument("--zip-child", nargs=2, metavar=("DATA_DIR", "OUT"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.zip_child:
        zip_child(Path(args.zip_child[0]), Path(args.zip_child[1]))
        return

    with tempfile.TemporaryDirectory(prefix="soe-bench-exports-") as temp:
        temp_path = Path(temp)
        data_dir = temp_path / "data"
        env = {**os.environ, "DJANGO_SETTINGS_MODULE": "lms.settings", "DEBUG": "1", "SOE_DATA_DIR": str(data_dir),
               "PYTHONPATH": str(ROOT)}
        env.pop("DATABASE_URL", None)
        env.pop("REDIS_URL", None)
        subprocess.run([sys.executable, "manage.py", "migrate", "--verbosity", "0"], cwd=ROOT, env=env, check=True)
        _setup(data_dir)
        started = time.perf_counter()
        build(args.certificates)
        print(f"built {args.certificates} certificates in {time.perf_counter() - started:.1f} s")

        csv_s, csv_bytes = _export("csv", temp_path / "records.csv")
        print(f"CSV:  {csv_s:6.2f} s, {csv_bytes / 1e6:7.2f} MB")
        json_s, json_bytes = _export("json", temp_path / "records.json")
        print(f"JSON: {json_s:6.2f} s, {json_bytes / 1e6:7.2f} MB")
        child = subprocess.run([sys.executable, __file__, "--zip-child", str(data_dir), str(temp_path / "records.zip")],
                               cwd=ROOT, env=env, check=True, capture_output=True, text=True)
        figures = json.loads(child.stdout.strip().splitlines()[-1])
        print(f"ZIP:  {figures['zip_s']:6.2f} s, {figures['zip_bytes'] / 1e6:7.2f} MB, peak RSS "
              f"{figures['zip_peak_rss_mb']:.0f} MB (before the export {figures['zip_baseline_rss_mb']:.0f} MB)")
        print(json.dumps({"certificates": args.certificates, **{k: round(v, 3) if isinstance(v, float) else v
                                                               for k, v in figures.items()},
                          "csv_s": round(csv_s, 3), "json_s": round(json_s, 3), "csv_bytes": csv_bytes,
                          "json_bytes": json_bytes}))


if __name__ == "__main__":
    main()
