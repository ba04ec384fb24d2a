"""Every page of every role in Swedish, a user's language from their profile or the browser,
and the catalogues in the repository (docs/languages.md).

The every-page check renders each page twice, once in English and once in Swedish, and takes the
words a reader sees (text, and the title, alt, aria-label and placeholder attributes; not
scripts). A word of the Swedish page that is also on the English one is an untranslated string,
unless it comes from the data (people's, organisations', courses' and stations' names, titles,
goals, questions and codes, which nobody translates) or it is on :data:`SAME_IN_BOTH`.
"""

from __future__ import annotations

import gettext as gettext_module
import io
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from django.conf import settings as django_settings
from django.test import Client
from django.urls import reverse
from django.utils import translation

from assignments import services as assignment_services
from assignments.models import Attempt, Verification
from assignments.verification import REJECTED_NOTE
from lms.accounts.services import profile_set_language
from lms.certification.models import Certificate
from lms.courses.models import Option, Question
from lms.jobs.services import jobs_run_pending
from lms.stations.models import Station
from simulator import metrics
from tests.lms.certification_helpers import complete
from tests.lms.factories import World, finished_attempt

ROOT = Path(__file__).resolve().parents[2]
# A difference a replay found, in simulator.replay's words: a diagnostic shown as it is made, in
# English, to the instructors reviewing a rejected attempt.
DIAGNOSTIC = "reported 0.86, replay gives 0.8 (difference -0.06 ratio)"

# Words a Swedish page shares with the English one by right, each for its reason:
SAME_IN_BOTH = {
    # the product, formats and standards: names, never translated
    "SOE", "PDF", "A4", "US", "Letter", "JSON", "json", "ZIP", "CSV", "xAPI", "Open", "Badge", "Badges",
    # the languages' own names on the language menu, as each speaker looks for theirs
    "English", "Svenska",
    # units, the metric shorthand p10 ("thickness p10") and the time zone
    "mm", "m³", "bar", "p10", "UTC",
    # Swedish month abbreviations spelt as the English ones (Django's, title-cased by "M")
    "Jan", "Feb", "Mar", "Apr", "Jun", "Jul", "Aug", "Sep", "Nov", "Dec",
    # Swedish words spelt as the English ones, with the same meaning
    "Status", "status", "Station", "station", "Version", "version", "Organisation",
    "organisation", "Person", "Robot", "start", "Start", "in", "under", "min", "data", "filter",
    "JavaScript",
    # Swedish words spelt as unrelated English ones: "of"/"on" (av/på) are not among them,
    # but "var" (each), "om" (if, about), "till" (to) and "dig" (you) are
    "var", "om", "till", "dig",
}
VISIBLE_ATTRIBUTES = ("title", "alt", "aria-label", "placeholder")
WORD = re.compile(r"[^\W\d_]{2,}")
CERTIFICATE_CODE = re.compile(r"\b[0-9A-Z]{4}(?:-[0-9A-Z]{4}){4}\b")  # a code, or the example of one
ADDRESS = re.compile(r"https?://\S+")  # the verification address a certificate prints


class _VisibleText(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.parts: list[str] = []
        self._hidden = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in ("script", "style"):
            self._hidden += 1
        for name, value in attrs:
            if value and (name in VISIBLE_ATTRIBUTES or (tag == "input" and name == "value"
                                                         and dict(attrs).get("type") in ("submit", "button"))):
                self.parts.append(value)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("script", "style") and self._hidden:
            self._hidden -= 1

    def handle_data(self, data: str) -> None:
        if not self._hidden and data.strip():
            self.parts.append(data)


def visible_text(html: str) -> list[str]:
    """The text a reader of ``html`` sees, one string per text node or visible attribute."""
    parser = _VisibleText()
    parser.feed(html)
    return parser.parts


def words(parts: list[str], data: list[str]) -> set[str]:
    """The words of ``parts``, without the ``data`` strings in them."""
    found: set[str] = set()
    for part in parts:
        for value in data:
            part = part.replace(value, " ")
        part = ADDRESS.sub(" ", CERTIFICATE_CODE.sub(" ", part))
        found.update(WORD.findall(part))
    return found


def untranslated(english: str, swedish: str, data: list[str]) -> set[str]:
    """The words the Swedish page shares with the English one that it should not."""
    return (words(visible_text(english), data) & words(visible_text(swedish), data)) - SAME_IN_BOTH


def _strings(document) -> set[str]:
    if isinstance(document, str):
        return {document}
    if isinstance(document, dict):
        document = list(document.values())
    if isinstance(document, list):
        return set().union(*(_strings(item) for item in document))
    return set()


def data_strings(world: World) -> list[str]:
    """What the world's people typed in (names, titles, goals, questions, codes): longest first,
    so that "Wall A" goes before "A"."""
    from django.contrib.auth import get_user_model

    from lms.accounts.models import Organisation
    from lms.courses.models import Course, Quiz

    values: set[str] = set()
    for user in get_user_model().objects.all():
        values.update({user.username, user.get_full_name(), user.first_name, user.last_name})
    values.update(Organisation.objects.values_list("name", flat=True))
    values.update(Station.objects.values_list("name", flat=True))
    for course in Course.objects.all():
        values.update({course.title, course.description})
    values.update(Quiz.objects.values_list("title", flat=True))
    values.update(Question.objects.values_list("text", flat=True))
    values.update(Option.objects.values_list("text", flat=True))
    for attempt in Attempt.objects.select_related("version__assignment"):
        assignment = attempt.version.assignment
        values.update({assignment.title, assignment.goal})
        values.update(_strings(attempt.version.scenario))  # environment and robot names
    values.update(Certificate.objects.values_list("code", flat=True))
    values.update(Certificate.objects.values_list("course_title", flat=True))
    values.update(Certificate.objects.values_list("course_version", flat=True))
    values.add(DIAGNOSTIC)
    # metric names are keys (simulator/metrics.py), the same in every language
    values.update(metric.name for metric in metrics.METRICS)
    return sorted((v for v in values if v), key=len, reverse=True)


@pytest.fixture
def full_world(world: World) -> World:
    """The world with every state a page shows: a certificate (student A completed the course),
    a rejected attempt and an attempt waiting for its station."""
    complete(world.a)
    jobs_run_pending()
    rejected = finished_attempt(world.b.student, world.b.assignment, verified=False, station=world.b.station)
    assignment_services.attempt_verification_record(attempt=rejected, verified=False, note=REJECTED_NOTE)
    # the replays' records, as assignments.verification writes them (summaries in English)
    Verification.objects.create(result=world.a.attempt.result, verified=True, replay_build="b1", steps=7200,
                                session_s=120.0, replay_s=1.3, summary="The server replayed the 7,200 steps …")
    Verification.objects.create(result=rejected.result, verified=False, replay_build="b1", differences=[
        {"key": "adhesion_ratio", "station": 0.86, "replay": 0.8, "message": DIAGNOSTIC}],
        summary="The replay does not reproduce what the station reported: adhesion_ratio.")
    assignment_services.attempt_launch(student=world.a.student, assignment=world.a.assignment,
                                       station=world.a.station, seed=2)
    return world


def role_pages(world: World) -> dict[str, tuple[object, list]]:
    """Every page of every role: the role's user (None: nobody logged in) and its pages (a
    path, or a path and the status it answers with)."""
    a = world.a
    certificate = Certificate.objects.get(holder=a.student)
    rejected = Attempt.objects.get(student=world.b.student, status="rejected")
    waiting = Attempt.objects.get(student=a.student, status="launched")
    course = reverse("courses:detail", args=[a.course.pk])
    assignment = reverse("courses:assignment", args=[a.course.pk, a.assignment.pk])
    quiz = reverse("courses:quiz", args=[a.course.pk])
    practice = reverse("courses:quiz_practice", args=[a.course.pk])
    attempt = reverse("assignments:attempt_detail", args=[a.attempt.pk])
    common = ["/", reverse("assignments:results"), reverse("certification:list"),
              reverse("certification:detail", args=[certificate.code]), reverse("accounts:account"),
              reverse("accounts:password_change"), reverse("accounts:password_done")]
    return {
        "nobody": (None, [reverse("home"), reverse("login"), reverse("certification:verify"),
                          reverse("certification:verify_code", args=[certificate.code]),
                          (reverse("certification:verify_code", args=["AAAA-AAAA-AAAA-AAAA-AAAA"]), 404),
                          reverse("badges:check"), ("/no-such-page/", 404)]),
        "student": (a.student, [*common, reverse("courses:list"), course, assignment, quiz, practice,
                                attempt, reverse("assignments:attempt_detail", args=[waiting.pk])]),
        "instructor": (a.instructor, [*common, reverse("courses:list"), course, assignment, quiz, practice,
                                      reverse("courses:roster", args=[a.course.pk]), attempt,
                                      reverse("assignments:attempt_detail", args=[waiting.pk]),
                                      reverse("assignments:monitor"), reverse("records:page")]),
        "company admin": (a.admin, [*common, reverse("courses:organisation"), attempt, reverse("records:page"),
                                    (reverse("assignments:monitor"), 403)]),
        "instructor of B": (world.b.instructor, [reverse("assignments:attempt_detail", args=[rejected.pk])]),
    }


def render(user, path: str, language: str, status: int = 200) -> str:
    """``path`` as ``user`` sees it in ``language``: their profile's language for someone logged
    in, the browser's Accept-Language for nobody."""
    client = Client()
    if user is None:
        response = client.get(path, HTTP_ACCEPT_LANGUAGE=language)
    else:
        profile_set_language(user=user, language=language)
        client.force_login(user)
        # the browser asks for the other language: the profile's must win
        response = client.get(path, HTTP_ACCEPT_LANGUAGE="sv" if language == "en" else "en")
    assert response.status_code == status, (path, response.status_code)
    assert response["Content-Language"] == language, path
    return response.content.decode()


@pytest.mark.parametrize("role", ["nobody", "student", "instructor", "company admin", "instructor of B"])
def test_every_page_of_every_role_is_in_swedish(full_world, role):
    data = data_strings(full_world)
    user, paths = role_pages(full_world)[role]
    found = {}
    for page in paths:
        path, status = (page, 200) if isinstance(page, str) else page
        english, swedish = render(user, path, "en", status), render(user, path, "sv", status)
        assert english != swedish, path
        if left := untranslated(english, swedish, data):
            found[path] = sorted(left)
    assert found == {}


def test_the_every_page_check_finds_a_string_without_its_translation(full_world, monkeypatch):
    """The check above can fail: with one message missing from the Swedish catalogue, the
    page that shows it is caught, and the English word is named."""
    swedish = translation.trans_real.translation("sv")
    translated = swedish.gettext
    monkeypatch.setattr(swedish, "gettext", lambda message: message if message == "My courses" else translated(message))
    data = data_strings(full_world)
    student = full_world.a.student
    path = reverse("home")  # the student's dashboard: "My courses" heads it
    assert untranslated(render(student, path, "en"), render(student, path, "sv"), data) == {"My", "courses"}


def test_the_forms_the_pages_answer_with_are_in_swedish(full_world, settings):
    data = data_strings(full_world)

    def both(send) -> tuple[str, str]:
        return send("en").content.decode(), send("sv").content.decode()

    wrong_password = both(lambda lang: Client().post(reverse("login"), {"username": "student_a", "password": "x"},
                                                     HTTP_ACCEPT_LANGUAGE=lang))
    assert "Försök igen" in wrong_password[1]
    assert untranslated(*wrong_password, data) == set()

    no_token = both(lambda lang: Client(enforce_csrf_checks=True).post(reverse("login"), {},
                                                                       HTTP_ACCEPT_LANGUAGE=lang))
    assert "Detta formulär har gått ut" in no_token[1]
    assert untranslated(*no_token, data) == set()

    settings.AXES_ENABLED = True
    def locked(lang: str):
        client = Client()
        for _ in range(django_settings.AXES_FAILURE_LIMIT):
            response = client.post(reverse("login"), {"username": f"student_b_{lang}", "password": "x"},
                                   HTTP_ACCEPT_LANGUAGE=lang, REMOTE_ADDR=f"203.0.113.{len(lang) + ord(lang[0])}")
        assert response.status_code == 429
        return response
    lockout = both(locked)
    assert "För många misslyckade inloggningar" in lockout[1]
    assert untranslated(*lockout, data + ["student_b_en", "student_b_sv"]) == set()


def test_the_account_page_sets_the_language_and_refuses_an_unknown_one(full_world):
    student = full_world.a.student
    client = Client()
    client.force_login(student)
    saved = client.post(reverse("accounts:account"), {"language": "sv"}, follow=True)
    page = saved.content.decode()
    assert saved["Content-Language"] == "sv" and "Ditt språk är sparat." in page
    assert 'lang="sv"' in page

    refused = client.post(reverse("accounts:account"), {"language": "fi"})
    assert refused.status_code == 200 and 'role="alert"' in refused.content.decode()
    assert client.get(reverse("courses:list"))["Content-Language"] == "sv"  # unchanged

    client.post(reverse("accounts:account"), {"language": ""})
    assert client.get(reverse("courses:list"), HTTP_ACCEPT_LANGUAGE="sv-SE,sv;q=0.9")["Content-Language"] == "sv"
    assert client.get(reverse("courses:list"), HTTP_ACCEPT_LANGUAGE="de,en;q=0.5")["Content-Language"] == "en"


def test_the_pages_scripts_get_their_words_in_the_pages_language(db):
    english = Client().get(reverse("javascript-catalog"), HTTP_ACCEPT_LANGUAGE="en").content.decode()
    swedish = Client().get(reverse("javascript-catalog"), HTTP_ACCEPT_LANGUAGE="sv").content.decode()
    trying_again = json.dumps({"Trying again.": "Försöker igen."})[1:-1]  # as the catalogue writes it
    assert trying_again not in english
    assert trying_again in swedish and json.dumps("Servern vägrade direktanslutningen; ladda om sidan.") in swedish


# --- the catalogues ------------------------------------------------------------------------------

CATALOGUES = sorted([*ROOT.glob("locale/*/LC_MESSAGES/*.po"), *ROOT.glob("simulator/locale/*/LC_MESSAGES/*.po")])


def test_there_is_a_catalogue_for_each_language_and_part():
    names = {str(path.relative_to(ROOT)) for path in CATALOGUES}
    assert names == {"locale/sv/LC_MESSAGES/django.po", "locale/sv/LC_MESSAGES/djangojs.po",
                     "simulator/locale/sv/LC_MESSAGES/soe.po"}
    assert [code for code, _name in django_settings.LANGUAGES] == ["en", "sv"]


@pytest.mark.parametrize("po", CATALOGUES, ids=lambda path: str(path.relative_to(ROOT)))
def test_each_catalogue_is_whole_and_its_mo_is_compiled_from_it(po, tmp_path):
    msgfmt = shutil.which("msgfmt")
    assert msgfmt, "the catalogue tests need GNU gettext's msgfmt (Debian package gettext)"
    compiled = tmp_path / "fresh.mo"
    checked = subprocess.run([msgfmt, "--check", "--statistics", "-o", str(compiled), str(po)],
                             capture_output=True, text=True)
    assert checked.returncode == 0, checked.stderr
    # every message translated: none empty, none fuzzy
    assert re.fullmatch(r"\d+ translated messages\.\n", checked.stderr), checked.stderr

    def catalogue(path: Path) -> dict:
        with path.open("rb") as file:
            return gettext_module.GNUTranslations(file)._catalog

    committed = po.with_suffix(".mo")
    assert committed.exists(), f"{committed} is missing: run scripts/catalogues.sh"
    assert catalogue(committed) == catalogue(compiled), f"{committed} is stale: run scripts/catalogues.sh"


# --- the PDFs ------------------------------------------------------------------------------------

def pdf_text(pdf: bytes) -> str:
    from pypdf import PdfReader

    return "\n".join(page.extract_text() for page in PdfReader(io.BytesIO(pdf)).pages)


def test_the_attempt_report_and_the_certificate_are_in_their_students_language(full_world):
    """Whoever downloads them, an attempt report is in its student's language and a certificate
    in its holder's: here an instructor who reads English gets the Swedish student's PDFs."""
    a = full_world.a
    data = data_strings(full_world)
    certificate = Certificate.objects.get(holder=a.student)
    instructor = Client()
    profile_set_language(user=a.instructor, language="en")
    instructor.force_login(a.instructor)

    def pdfs(language: str) -> tuple[str, str]:
        profile_set_language(user=a.student, language=language)
        report = instructor.get(reverse("assignments:attempt_report", args=[a.attempt.pk]))
        issued = instructor.get(reverse("certification:pdf", args=[certificate.code]))
        assert report.status_code == issued.status_code == 200
        return pdf_text(report.content), pdf_text(issued.content)

    (report_en, certificate_en), (report_sv, certificate_sv) = pdfs("en"), pdfs("sv")
    assert "Attempt report" in report_en and "Page 1 of" in report_en
    assert "Försöksrapport" in report_sv and "Sida 1 av" in report_sv and "Nyckeltal" in report_sv
    assert "Härmed intygas att" in certificate_sv and "har genomfört kursen" in certificate_sv
    for english, swedish in ((report_en, report_sv), (certificate_en, certificate_sv)):
        shared = (words([english], data) & words([swedish], data)) - SAME_IN_BOTH
        assert shared == set()


def test_the_server_error_page_is_in_the_requests_language():
    from django.template.loader import render_to_string

    with translation.override("sv"):
        page = render_to_string("500.html")
    assert 'lang="sv"' in page and "Serverfel" in page
    with translation.override("en"):
        assert "Server error" in render_to_string("500.html")
