"""The attempt report and certificate PDFs, read back as a person or a phone would read them:
the text through pypdf, the QR code from the rendered page through zxing-cpp."""

from __future__ import annotations

import io
import math
from dataclasses import replace
from datetime import UTC, date, datetime, timedelta

import pypdfium2
import pytest
import zxingcpp
from PIL import Image
from pypdf import PdfReader

from lms.reports import fonts as fonts_module
from lms.reports.documents import (
    AttemptReport,
    CertificateDocument,
    Comment,
    Difference,
    NozzlePath,
    Override,
    RequirementRow,
    SeriesPlot,
    Verification,
)
from lms.reports.pdf import attempt_report_pdf, certificate_pdf

A4_PT = (595.28, 841.89)
LETTER_PT = (612.0, 792.0)
MM_PER_PT = 25.4 / 72
STARTED = datetime(2025, 3, 4, 14, 5, tzinfo=UTC)


def _thickness_png() -> bytes:
    image = Image.new("RGB", (320, 160))
    image.putdata([(x * 255 // 320, 120, 255 - y * 255 // 160)
                   for y in range(160) for x in range(320)])
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


def _report(**changes) -> AttemptReport:
    times = tuple(float(t) for t in range(0, 181, 5))
    path = tuple((1.5 * math.cos(t / 20), 0.8 * math.sin(t / 11)) for t in times)
    report = AttemptReport(
        student="Åsa Öberg",
        organisation="Bergbyggarna i Västerås AB",
        assignment="Tjockleksstyrning på vägg",
        version=3,
        date=STARTED,
        station="Station Göteborg 2",
        outcome="passed",
        score=84.0,
        ended="All requirements met",
        requirements=(
            RequirementRow("Adhesion ratio", "≥ 80 %", "84 %", True),
            RequirementRow("Rebound", "≤ 12 %", "15.5 %", False),
            RequirementRow("Mean thickness", "≥ 50 mm", "—", None),
        ),
        key_figures=(("Concrete used", "1.8 m³"), ("Sprayed time", "142 s"),
                     ("Mean distance", "1.4 m")),
        thickness_map_png=_thickness_png(),
        thickness_legend="Blue: under 30 mm · green: 50 mm · red: over 80 mm",
        plots=(
            SeriesPlot("Adhesion ratio", "%", times, tuple(70 + 10 * math.sin(t / 30)
                                                           for t in times), threshold=80.0),
            SeriesPlot("Nozzle distance", "m", times, tuple(1.2 + 0.3 * math.cos(t / 17)
                                                            for t in times)),
        ),
        nozzle_path=NozzlePath(path, tuple(i % 12 < 8 for i in range(len(path))),
                               ((-2.0, -1.0), (2.0, -1.0), (2.0, 1.0), (-2.0, 1.0))),
        verification=Verification("rejected", "The replay used 0.3 m³ less concrete.",
                                  (Difference("Concrete used", "1.8 m³", "1.5 m³"),)),
        overrides=(Override(STARTED + timedelta(days=1), "Björn Ängström",
                            "The pump stalled through no fault of hers", "score 62 → 84"),),
        comments=(Comment(STARTED + timedelta(days=1), "Björn Ängström",
                          "Håll munstycket vinkelrätt mot berget."),),
        generated_at=STARTED + timedelta(days=2),
    )
    return replace(report, **changes)


def _certificate(**changes) -> CertificateDocument:
    document = CertificateDocument(
        holder="Åsa Öberg",
        organisation="Bergbyggarna i Västerås AB",
        course="Sprutbetong – grundkurs",
        course_version="2",
        issued=date(2025, 3, 10),
        valid_until=date(2028, 3, 10),
        passed=(("Start och avstängning", "score 92 · 210 s"),
                ("Tjockleksstyrning på vägg", "score 84 · mean 52 mm · rebound 9 %")),
        code="SOE-7KQ4-M2XD",
        verify_url="https://lms.example.se/verify/SOE-7KQ4-M2XD",
    )
    return replace(document, **changes)


def _text(pdf: bytes) -> list[str]:
    return [page.extract_text() for page in PdfReader(io.BytesIO(pdf)).pages]


def _fonts(pdf: bytes) -> list[dict]:
    found = []
    for page in PdfReader(io.BytesIO(pdf)).pages:
        for font in page["/Resources"].get("/Font", {}).values():
            found.append(font.get_object())
    return found


def _images(pdf: bytes) -> set:
    images = set()
    for page in PdfReader(io.BytesIO(pdf)).pages:
        for ref in page["/Resources"].get("/XObject", {}).values():
            if ref.get_object()["/Subtype"] == "/Image":
                images.add(ref.idnum)
    return images


def _qr_codes(pdf: bytes) -> list[tuple[str, float]]:
    """Each QR code on the first page: its text and how wide the symbol is printed (mm)."""
    scale = 3.0
    image = pypdfium2.PdfDocument(pdf)[0].render(scale=scale).to_pil()
    return [(code.text, (code.position.top_right.x - code.position.top_left.x) / scale * MM_PER_PT)
            for code in zxingcpp.read_barcodes(image)]


def test_attempt_report_reads_as_written():
    text = "\n".join(_text(attempt_report_pdf(_report())))
    for expected in ("Åsa Öberg", "Bergbyggarna i Västerås AB", "Tjockleksstyrning på vägg",
                     "version 3", "Station Göteborg 2", "2025-03-04 14:05 UTC", "84 / 100",
                     "All requirements met", "Adhesion ratio", "≥ 80 %", "84 %", "15.5 %",
                     "Not met", "Not decided", "1.8 m³", "Rejected", "1.5 m³",
                     "Björn Ängström", "score 62 → 84", "Håll munstycket vinkelrätt mot berget.",
                     "Blue: under 30 mm", "Page 1 of"):
        assert expected in text, expected


def test_empty_sections_say_so():
    report = _report(thickness_map_png=None, plots=(), nozzle_path=None, overrides=(),
                     comments=(), score=None)
    pdf = attempt_report_pdf(report)
    text = "\n".join(_text(pdf))
    assert "No thickness map was stored" in text
    assert "No nozzle path was recorded" in text
    assert "not scored" in text
    assert text.count("None") == 2
    assert _images(pdf) == set()


def test_titles_and_authors_are_set():
    report = PdfReader(io.BytesIO(attempt_report_pdf(_report(lms_name="SOE Norr")))).metadata
    assert report.title == "Attempt report — Åsa Öberg — Tjockleksstyrning på vägg"
    assert report.author == "SOE Norr"
    assert "version 3" in report.subject
    certificate = PdfReader(io.BytesIO(certificate_pdf(_certificate(issuer="SOE Syd")))).metadata
    assert certificate.title == "Certificate — Åsa Öberg — Sprutbetong – grundkurs"
    assert certificate.author == "SOE Syd"
    assert "SOE-7KQ4-M2XD" in certificate.subject


@pytest.mark.parametrize("build", [lambda: attempt_report_pdf(_report()),
                                   lambda: certificate_pdf(_certificate())],
                         ids=["report", "certificate"])
def test_every_font_is_embedded(build):
    found = _fonts(build())
    assert found
    for font in found:
        descriptor = (font["/DescendantFonts"][0].get_object() if font["/Subtype"] == "/Type0"
                      else font)["/FontDescriptor"].get_object()
        assert "/FontFile2" in descriptor, font["/BaseFont"]


@pytest.mark.parametrize(("page_size", "expected"), [("A4", A4_PT), ("letter", LETTER_PT)])
def test_both_documents_come_in_both_page_sizes(page_size, expected):
    for pdf in (attempt_report_pdf(_report(), page_size=page_size),
                certificate_pdf(_certificate(), page_size=page_size)):
        for page in PdfReader(io.BytesIO(pdf)).pages:
            assert float(page.mediabox.width) == pytest.approx(expected[0], abs=1)
            assert float(page.mediabox.height) == pytest.approx(expected[1], abs=1)


def test_an_unknown_page_size_is_refused():
    with pytest.raises(ValueError, match="'A4' or 'letter'"):
        attempt_report_pdf(_report(), page_size="A5")
    with pytest.raises(ValueError, match="'A4' or 'letter'"):
        certificate_pdf(_certificate(), page_size="legal")


def test_a_long_report_runs_onto_numbered_pages():
    report = _report(
        requirements=tuple(RequirementRow(f"Requirement number {i}", "≥ 50 mm", f"{i} mm", i > 20)
                           for i in range(60)),
        overrides=tuple(Override(STARTED, "Björn Ängström", f"Reason number {i}", "score 1 → 2")
                        for i in range(40)),
    )
    pages = _text(attempt_report_pdf(report))
    assert len(pages) >= 3
    for number, text in enumerate(pages, start=1):
        assert f"Page {number} of {len(pages)}" in text
    joined = "\n".join(pages)
    assert "Requirement number 59" in joined and "Reason number 39" in joined
    # The table's header row is repeated on the page it runs onto.
    assert pages[1].count("Threshold") == 1


def test_charts_are_vector_drawings_and_the_thickness_map_the_only_image():
    with_map = attempt_report_pdf(_report())
    assert len(_images(with_map)) == 1
    without_map = attempt_report_pdf(_report(thickness_map_png=None))
    assert _images(without_map) == set()
    text = "\n".join(_text(with_map))
    for label in ("time (s)", "threshold 80", "spraying", "moving, not spraying", "x (m)"):
        assert label in text, label


def test_a_broken_thickness_map_is_refused():
    with pytest.raises(ValueError, match="not a readable image"):
        attempt_report_pdf(_report(thickness_map_png=b"\x89PNG not really"))


def test_a_series_without_a_time_for_each_value_is_refused():
    with pytest.raises(ValueError, match="2 times but 3 values"):
        SeriesPlot("Rebound", "%", (0.0, 1.0), (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="3 points but 2 spraying flags"):
        NozzlePath(((0, 0), (1, 0), (1, 1)), (True, False))


def test_text_the_font_cannot_draw_does_not_stop_the_report():
    pdf = attempt_report_pdf(_report(student="Zoë <Nagy> & Ződ 漢字"))
    text = "\n".join(_text(pdf))
    assert "Zoë <Nagy> & Z" in text
    assert "漢字" not in text and "??" in text


@pytest.fixture
def only_pip_fonts(monkeypatch, tmp_path):
    """A machine without DejaVu, like a fresh one with only what pip installs."""
    monkeypatch.setattr(fonts_module, "SYSTEM_FONT_DIRS", (tmp_path,))
    fonts_module.fonts.cache_clear()
    yield
    fonts_module.fonts.cache_clear()


def test_reportlabs_own_vera_prints_swedish_letters(only_pip_fonts):
    pdf = certificate_pdf(_certificate(holder="Åsa Öberg-Kovács Ő"))
    assert all("Vera" in str(font["/BaseFont"]) for font in _fonts(pdf))
    text = "\n".join(_text(pdf))
    assert "Åsa Öberg-Kovács O" in text
    assert "Sprutbetong – grundkurs" in text


def test_certificate_reads_as_written():
    pages = _text(certificate_pdf(_certificate()))
    assert len(pages) == 1
    # A line break reads as a space.
    text = " ".join(pages[0].split())
    for expected in ("Åsa Öberg", "Bergbyggarna i Västerås AB", "Sprutbetong – grundkurs",
                     "version 2", "2025-03-10", "10 March 2025", "2028-03-10", "10 March 2028",
                     "Start och avstängning", "mean 52 mm", "SOE-7KQ4-M2XD",
                     "Verify at https://lms.example.se/verify/SOE-7KQ4-M2XD", "Page 1 of 1"):
        assert expected in text, expected
    assert "Revoked" not in text


def test_a_revoked_certificate_says_so():
    note = "Revoked on 2025-05-02: issued in error — återkallad"
    text = _text(certificate_pdf(_certificate(status_note=note)))[0]
    assert note in " ".join(text.split())


def test_a_certificate_with_many_assignments_stays_on_one_page():
    passed = tuple((f"Övning {i}", "score 90 · 200 s") for i in range(40))
    pdf = certificate_pdf(_certificate(passed=passed))
    pages = _text(pdf)
    assert len(pages) == 1
    assert "Övning 39" in pages[0]
    [(text, width_mm)] = _qr_codes(pdf)
    assert text == _certificate().verify_url
    assert width_mm >= 30


@pytest.mark.parametrize("page_size", ["A4", "letter"])
def test_the_qr_code_opens_the_verification_page(page_size):
    url = "https://lms.example.se/verify/SOE-7KQ4-M2XD?lang=sv"
    [(text, width_mm)] = _qr_codes(certificate_pdf(_certificate(verify_url=url),
                                                   page_size=page_size))
    assert text == url
    assert width_mm >= 30
