"""SOE's two PDFs, laid out with reportlab's platypus: the attempt report and the certificate.

``attempt_report_pdf`` and ``certificate_pdf`` take the plain dataclasses of
``lms.reports.documents`` and return the PDF's bytes; they read nothing else. Both come in A4
or US Letter, embed their one TrueType family (``lms.reports.fonts``), carry a title, author
and subject, and number their pages "Page N of M". Charts are vector drawings; the only image
an attempt report holds is the stored thickness map. Their words are in the active language
(Django's catalogue): the callers render a person's PDF inside ``translation.override`` of that
person's language, and the PDF's ``lang`` says which it is.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from datetime import date, datetime
from typing import Any
from xml.sax.saxutils import escape

from django.utils.formats import date_format
from django.utils.translation import get_language, gettext
from reportlab.graphics.barcode.qr import QrCodeWidget
from reportlab.graphics.shapes import Drawing
from reportlab.lib import colors
from reportlab.lib.enums import TA_CENTER
from reportlab.lib.pagesizes import A4, letter
from reportlab.lib.styles import ParagraphStyle
from reportlab.lib.units import mm
from reportlab.lib.utils import ImageReader
from reportlab.pdfbase.pdfmetrics import stringWidth
from reportlab.pdfgen.canvas import Canvas
from reportlab.platypus import (
    Flowable,
    Image,
    KeepInFrame,
    KeepTogether,
    Paragraph,
    SimpleDocTemplate,
    Spacer,
    Table,
    TableStyle,
)

from lms.reports.charts import blank_drawing, nozzle_chart, series_chart
from lms.reports.documents import AttemptReport, CertificateDocument, Verification
from lms.reports.fonts import FontSet, drawable, fonts
from lms.reports.palette import ACCENT, BAD, GOOD, HEAD_FILL, INK, MUTED, PENDING, RULE

PAGE_SIZES = {"a4": A4, "letter": letter}
MARGIN = 18 * mm  # from the paper's edge to the text, on every side
HEADER_SPACE = 6 * mm  # the running header's band above the text
FRAME_PADDING = 6  # pt, platypus' padding inside its frame, taken off the margins

TINTS = {GOOD: colors.HexColor("#ecfdf5"), BAD: colors.HexColor("#fef2f2"),
         PENDING: colors.HexColor("#fffbeb")}

# --- shared pieces -------------------------------------------------------------------------

def _page_size(page_size: str) -> tuple[float, float]:
    try:
        return PAGE_SIZES[page_size.lower()]
    except (KeyError, AttributeError):
        raise ValueError(
            f"page_size must be 'A4' or 'letter', not {page_size!r}"
        ) from None


class _Styles:
    """The paragraph styles of one document, all in the embedded family."""

    def __init__(self, family: FontSet) -> None:
        self.fonts = family
        base = ParagraphStyle("body", fontName=family.sans, fontSize=9.5, leading=13,
                              textColor=INK)
        self.body = base
        self.small = ParagraphStyle("small", base, fontSize=8, leading=10.5, textColor=MUTED)
        self.caption = ParagraphStyle("caption", self.small, fontName=family.italic)
        self.cell = ParagraphStyle("cell", base, fontSize=8.5, leading=11)
        self.cell_head = ParagraphStyle("cell_head", self.cell, fontName=family.bold)
        self.title = ParagraphStyle("title", base, fontName=family.bold, fontSize=20, leading=25,
                                    spaceAfter=2)
        self.subtitle = ParagraphStyle("subtitle", base, fontSize=11.5, leading=15,
                                       textColor=MUTED, spaceAfter=10)
        self.heading = ParagraphStyle("heading", base, fontName=family.bold, fontSize=12.5,
                                      leading=16, spaceBefore=14, spaceAfter=6,
                                      textColor=ACCENT)

    def p(self, text: str, style: ParagraphStyle | None = None, *, bold: bool = False,
          color: colors.Color | None = None) -> Paragraph:
        """A paragraph of plain ``text``: escaped for platypus' markup, drawable in the font."""
        style = style or self.body
        if bold:
            style = ParagraphStyle(f"{style.name}_bold", style, fontName=self.fonts.bold)
        if color is not None:
            style = ParagraphStyle(f"{style.name}_color", style, textColor=color)
        safe = escape(drawable(text, style.fontName)).replace("\n", "<br/>")
        return Paragraph(safe, style)


def _numbered_canvas(family: FontSet, footer: str) -> type[Canvas]:
    """A canvas that holds its pages back until the end, so each can say "Page N of M"."""

    class NumberedCanvas(Canvas):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            self._pages: list[dict[str, Any]] = []

        def showPage(self) -> None:
            self._pages.append(dict(self.__dict__))
            self._startPage()

        def save(self) -> None:
            for number, state in enumerate(self._pages, start=1):
                self.__dict__.update(state)
                self._footer(number, len(self._pages))
                super().showPage()
            super().save()

        def _footer(self, number: int, total: int) -> None:
            width, _ = self._pagesize
            self.saveState()
            self.setFont(family.sans, 7.5)
            self.setFillColor(MUTED)
            self.drawString(MARGIN, 10 * mm, drawable(footer, family.sans))
            self.drawRightString(width - MARGIN, 10 * mm, drawable(
                gettext("Page %(number)s of %(total)s") % {"number": number, "total": total}, family.sans))
            self.restoreState()

    return NumberedCanvas


def _header(family: FontSet, left: str, right: str) -> Callable[[Canvas, Any], None]:
    """The running header: the LMS's name, the document's kind, a hairline under them."""

    def draw(canvas: Canvas, doc: Any) -> None:
        width, height = doc.pagesize
        y = height - 12 * mm
        canvas.saveState()
        canvas.setFont(family.bold, 9)
        canvas.setFillColor(ACCENT)
        canvas.drawString(MARGIN, y, drawable(left, family.bold))
        canvas.setFont(family.sans, 8)
        canvas.setFillColor(MUTED)
        canvas.drawRightString(width - MARGIN, y, drawable(right, family.sans))
        canvas.setStrokeColor(RULE)
        canvas.setLineWidth(0.5)
        canvas.line(MARGIN, y - 2.5 * mm, width - MARGIN, y - 2.5 * mm)
        canvas.restoreState()

    return draw


def _text_area(page_size: str, *, header: bool) -> tuple[float, float]:
    """The width and height the flowables have on a page (pt)."""
    width, height = _page_size(page_size)
    return width - 2 * MARGIN, height - 2 * MARGIN - (HEADER_SPACE if header else 0)


def _build(flowables: Sequence[Flowable], *, page_size: str, family: FontSet, title: str,
           author: str, subject: str, footer: str, header: bool,
           on_page: Callable[[Canvas, Any], None]) -> bytes:
    buffer = io.BytesIO()
    inset = MARGIN - FRAME_PADDING
    doc = SimpleDocTemplate(
        buffer, pagesize=_page_size(page_size), title=title, author=author, subject=subject,
        creator=author, lang=get_language() or "en", displayDocTitle=True, initialFontName=family.sans,
        leftMargin=inset, rightMargin=inset, bottomMargin=inset,
        topMargin=inset + (HEADER_SPACE if header else 0),
    )
    doc.build(list(flowables), onFirstPage=on_page, onLaterPages=on_page,
              canvasmaker=_numbered_canvas(family, footer))
    return buffer.getvalue()


def _when(moment: datetime) -> str:
    text = moment.strftime("%Y-%m-%d %H:%M")
    zone = moment.tzname() if moment.tzinfo else None
    return f"{text} {zone}" if zone else text


def _readable(day: date) -> str:
    """``"4 May 2028"``, the month's name in the active language."""
    return date_format(day, "j F Y")


def _table(rows: list[list[Any]], widths: Sequence[float], family: FontSet, *,
           header: bool = True, extra: Sequence[tuple] = ()) -> Table:
    """A table with hairlines between rows and, when ``header``, a shaded header row that is
    repeated on every page the table runs onto."""
    table = Table(rows, colWidths=list(widths), repeatRows=1 if header else 0, hAlign="LEFT")
    style = [
        *_plain_cells(family),
        ("VALIGN", (0, 0), (-1, -1), "TOP"),
        ("TOPPADDING", (0, 0), (-1, -1), 3.5),
        ("BOTTOMPADDING", (0, 0), (-1, -1), 3.5),
        ("LEFTPADDING", (0, 0), (-1, -1), 5),
        ("RIGHTPADDING", (0, 0), (-1, -1), 5),
        ("LINEBELOW", (0, 0), (-1, -1), 0.4, RULE),
    ]
    if header:
        style += [("BACKGROUND", (0, 0), (-1, 0), HEAD_FILL),
                  ("LINEBELOW", (0, 0), (-1, 0), 0.8, MUTED)]
    table.setStyle(TableStyle(style + list(extra)))
    return table


def _plain_cells(family: FontSet) -> list[tuple]:
    """Cells in the embedded family: a table names its cells' font in the PDF even when every
    cell holds a paragraph of its own, and reportlab's default is the base-14 Helvetica."""
    return [("FONTNAME", (0, 0), (-1, -1), family.sans)]


def _none(styles: _Styles) -> Paragraph:
    return styles.p(gettext("None"), styles.small)


# --- the attempt report --------------------------------------------------------------------

def _outcome_color(outcome: str) -> colors.Color:
    # The outcome may carry a note after its first words ("passed (awaiting verification…)").
    word = outcome.strip().lower()
    if word.startswith((gettext("not passed"), gettext("rejected"), "failed", "fail", "not passed", "rejected")):
        return BAD
    if word.startswith((gettext("passed"), gettext("verified"), "passed", "pass", "verified")):
        return GOOD
    return INK


def _report_summary(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    score = gettext("not scored") if report.score is None else f"{report.score:.0f} / 100"
    assignment = gettext("%(assignment)s (version %(version)s)") % {"assignment": report.assignment,
                                                                     "version": report.version}
    pairs = [
        (gettext("Student"), styles.p(report.student, styles.cell, bold=True)),
        (gettext("Organisation"), styles.p(report.organisation, styles.cell)),
        (gettext("Assignment"), styles.p(assignment, styles.cell)),
        (gettext("Station"), styles.p(report.station, styles.cell)),
        (gettext("Date"), styles.p(_when(report.date), styles.cell)),
        (gettext("Ended"), styles.p(report.ended, styles.cell)),
        (gettext("Outcome"), styles.p(report.outcome, styles.cell, bold=True,
                                      color=_outcome_color(report.outcome))),
        (gettext("Score"), styles.p(score, styles.cell, bold=True)),
    ]
    rows = [[styles.p(a, styles.small), va, styles.p(b, styles.small), vb]
            for (a, va), (b, vb) in zip(pairs[::2], pairs[1::2], strict=True)]
    label = 24 * mm
    return [_table(rows, [label, width / 2 - label] * 2, styles.fonts, header=False)]


def _requirements(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    flowables: list[Flowable] = [styles.p(gettext("Requirements"), styles.heading)]
    if not report.requirements:
        return flowables + [_none(styles)]
    verdicts = {True: (gettext("Met"), GOOD), False: (gettext("Not met"), BAD),
                None: (gettext("Not decided"), MUTED)}
    rows = [[styles.p(h, styles.cell_head) for h in (gettext("Metric"), gettext("Threshold"),
                                                     gettext("Value"), gettext("Met"))]]
    extra = []
    for index, row in enumerate(report.requirements, start=1):
        word, color = verdicts[row.met]
        rows.append([styles.p(row.metric, styles.cell), styles.p(row.threshold, styles.cell),
                     styles.p(row.value, styles.cell),
                     styles.p(word, styles.cell, bold=True, color=color)])
        if row.met is False:
            extra.append(("BACKGROUND", (0, index), (-1, index), TINTS[BAD]))
    fractions = (0.44, 0.2, 0.18, 0.18)
    return flowables + [_table(rows, [width * f for f in fractions], styles.fonts, extra=extra)]


def _key_figures(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    flowables: list[Flowable] = [styles.p(gettext("Key figures"), styles.heading)]
    if not report.key_figures:
        return flowables + [_none(styles)]
    cells = [(styles.p(label, styles.small), styles.p(value, styles.cell, bold=True))
             for label, value in report.key_figures]
    if len(cells) % 2:
        cells.append((Spacer(0, 0), Spacer(0, 0)))
    rows = [[*left, *right] for left, right in zip(cells[::2], cells[1::2], strict=True)]
    widths = [width * f for f in (0.3, 0.2, 0.3, 0.2)]
    return flowables + [_table(rows, widths, styles.fonts, header=False)]


def _thickness_map(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    heading = styles.p(gettext("Thickness map"), styles.heading)
    if report.thickness_map_png is None:
        return [heading, styles.p(gettext("No thickness map was stored for this attempt."), styles.small)]
    try:
        reader = ImageReader(io.BytesIO(report.thickness_map_png))
        pixels_wide, pixels_high = reader.getSize()
    except Exception as error:  # PIL raises a different error for each way an image is broken
        raise ValueError(f"the thickness map is not a readable image: {error}") from error
    scale = min(width / pixels_wide, 105 * mm / pixels_high)
    image = Image(io.BytesIO(report.thickness_map_png), width=pixels_wide * scale,
                  height=pixels_high * scale)
    image.hAlign = "CENTER"
    caption = styles.p(report.thickness_legend, styles.caption) if report.thickness_legend else None
    return [KeepTogether([heading, image, Spacer(0, 3)] + ([caption] if caption else []))]


def _plots(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    heading = styles.p(gettext("Over time"), styles.heading)
    if not report.plots:
        return [heading, styles.p(gettext("No series were recorded for this attempt."), styles.small)]
    charts = [series_chart(plot, width=width, height=52 * mm, fonts=styles.fonts)
              for plot in report.plots]
    spaced: list[Flowable] = []
    for chart in charts:
        spaced += [chart, Spacer(0, 4 * mm)]
    return [KeepTogether([heading, spaced[0]]), *spaced[1:]]


def _nozzle_path(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    heading = styles.p(gettext("Nozzle path"), styles.heading)
    if report.nozzle_path is None:
        return [heading, styles.p(gettext("No nozzle path was recorded for this attempt."), styles.small)]
    chart = nozzle_chart(report.nozzle_path, width=width, height=85 * mm, fonts=styles.fonts)
    return [KeepTogether([heading, chart])]


def _verification_color(verification: Verification) -> colors.Color:
    status = verification.status.strip().lower()
    return {"verified": GOOD, "rejected": BAD, gettext("verified"): GOOD,
            gettext("rejected"): BAD}.get(status, PENDING)


def _verification(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    verification = report.verification
    color = _verification_color(verification)
    status = verification.status[:1].upper() + verification.status[1:]
    box = Table([[styles.p(status, styles.body, bold=True, color=color)],
                 [styles.p(verification.summary, styles.cell)]], colWidths=[width])
    box.setStyle(TableStyle([
        *_plain_cells(styles.fonts),
        ("BACKGROUND", (0, 0), (-1, -1), TINTS[color]),
        ("BOX", (0, 0), (-1, -1), 0.8, color),
        ("LEFTPADDING", (0, 0), (-1, -1), 8),
        ("TOPPADDING", (0, 0), (-1, 0), 6),
        ("BOTTOMPADDING", (0, -1), (-1, -1), 7),
    ]))
    flowables: list[Flowable] = [styles.p(gettext("Verification"), styles.heading), box]
    if verification.differences:
        rows = [[styles.p(h, styles.cell_head) for h in (gettext("Metric"), gettext("Station"), gettext("Replay"))]]
        rows += [[styles.p(d.metric, styles.cell), styles.p(d.station, styles.cell),
                  styles.p(d.replay, styles.cell)] for d in verification.differences]
        flowables += [Spacer(0, 3 * mm),
                      styles.p(gettext("Where the replay differs from the station"), styles.small),
                      Spacer(0, 1.5 * mm),
                      _table(rows, [width * f for f in (0.44, 0.28, 0.28)], styles.fonts)]
    # Short as it usually is, the section stays on one page; a long one still flows on.
    return [KeepTogether(flowables)]


def _overrides(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    flowables: list[Flowable] = [styles.p(gettext("Instructor overrides"), styles.heading)]
    if not report.overrides:
        return flowables + [_none(styles)]
    rows = [[styles.p(h, styles.cell_head) for h in (gettext("When"), gettext("By"), gettext("Change"),
                                                     gettext("Reason"))]]
    rows += [[styles.p(_when(o.at), styles.cell), styles.p(o.by, styles.cell),
              styles.p(o.change, styles.cell), styles.p(o.reason, styles.cell)]
             for o in report.overrides]
    widths = [width * f for f in (0.21, 0.19, 0.22, 0.38)]
    return flowables + [_table(rows, widths, styles.fonts)]


def _comments(report: AttemptReport, styles: _Styles, width: float) -> list[Flowable]:
    flowables: list[Flowable] = [styles.p(gettext("Instructor comments"), styles.heading)]
    if not report.comments:
        return flowables + [_none(styles)]
    rows = [[styles.p(h, styles.cell_head) for h in (gettext("When"), gettext("By"), gettext("Comment"))]]
    rows += [[styles.p(_when(c.at), styles.cell), styles.p(c.by, styles.cell),
              styles.p(c.text, styles.cell)] for c in report.comments]
    widths = [width * f for f in (0.21, 0.19, 0.6)]
    return flowables + [_table(rows, widths, styles.fonts)]


def attempt_report_pdf(report: AttemptReport, *, page_size: str = "A4") -> bytes:
    """The attempt report as PDF bytes, on ``page_size`` "A4" or "letter".

    Raises ValueError for another page size or a thickness map that is not a readable image.
    """
    width, _ = _text_area(page_size, header=True)
    family = fonts()
    styles = _Styles(family)
    flowables: list[Flowable] = [
        styles.p(gettext("Attempt report"), styles.title),
        styles.p(f"{report.student} — {report.assignment}", styles.subtitle),
    ]
    for section in (_report_summary, _requirements, _key_figures, _thickness_map, _plots,
                    _nozzle_path, _verification, _overrides, _comments):
        flowables += section(report, styles, width)
    return _build(
        flowables, page_size=page_size, family=family,
        title=gettext("Attempt report") + f" — {report.student} — {report.assignment}",
        author=report.lms_name,
        subject=gettext("%(assignment)s, version %(version)s: attempt of %(student)s (%(organisation)s) "
                        "on %(date)s") % {"assignment": report.assignment, "version": report.version,
                                          "student": report.student, "organisation": report.organisation,
                                          "date": _when(report.date)},
        footer=gettext("%(lms)s · generated %(when)s") % {"lms": report.lms_name, "when": _when(report.generated_at)},
        header=True, on_page=_header(family, report.lms_name, gettext("Attempt report")),
    )


# --- the certificate -----------------------------------------------------------------------

QR_SIZE = 42 * mm  # the code with its quiet zone; the symbol itself is over 30 mm across
BORDER = 12 * mm  # from the paper's edge to the certificate's outer rule
MIN_GAP = 8 * mm  # at the least between the passed assignments and the verification block


def _qr_code(url: str, family: FontSet) -> Drawing:
    """The verification address as a QR code, ``QR_SIZE`` across including its quiet zone of
    four modules (the widget's border), medium error correction."""
    widget = QrCodeWidget(url, barLevel="M", barBorder=4)
    x0, y0, x1, y1 = widget.getBounds()
    drawing = blank_drawing(QR_SIZE, QR_SIZE, family,
                            transform=[QR_SIZE / (x1 - x0), 0, 0, QR_SIZE / (y1 - y0), 0, 0])
    drawing.add(widget)
    drawing.hAlign = "CENTER"
    return drawing


def _certificate_styles(styles: _Styles) -> dict[str, ParagraphStyle]:
    family = styles.fonts
    centred = ParagraphStyle("centred", styles.body, alignment=TA_CENTER)
    return {
        "issuer": ParagraphStyle("issuer", centred, fontName=family.bold, fontSize=10,
                                 leading=13, textColor=ACCENT),
        "kicker": ParagraphStyle("kicker", centred, fontName=family.bold, fontSize=32,
                                 leading=38, textColor=ACCENT),
        "lead": ParagraphStyle("lead", centred, fontSize=11, leading=15, textColor=MUTED),
        "holder": ParagraphStyle("holder", centred, fontName=family.bold, fontSize=28,
                                 leading=34),
        "course": ParagraphStyle("course", centred, fontName=family.bold, fontSize=17,
                                 leading=22),
        "heading": ParagraphStyle("passed", styles.heading, alignment=TA_CENTER),
        "note": ParagraphStyle("note", centred, fontName=family.bold, fontSize=12, leading=16,
                               textColor=BAD),
        "code": ParagraphStyle("code", styles.body, fontName=family.mono_bold, fontSize=15,
                               leading=19),
        "url": ParagraphStyle("url", centred, fontSize=7, leading=9, textColor=MUTED),
    }


def _status_note(note: str, styles: _Styles, looks: dict, width: float) -> list[Flowable]:
    if not note:
        return []
    box = Table([[styles.p(note, looks["note"])]], colWidths=[width * 0.8])
    box.setStyle(TableStyle([*_plain_cells(styles.fonts),
                             ("BOX", (0, 0), (-1, -1), 1.5, BAD),
                             ("BACKGROUND", (0, 0), (-1, -1), TINTS[BAD]),
                             ("TOPPADDING", (0, 0), (-1, -1), 7),
                             ("BOTTOMPADDING", (0, 0), (-1, -1), 8)]))
    return [Spacer(0, 4 * mm), box]


def _certificate_heading(document: CertificateDocument, styles: _Styles, looks: dict
                         ) -> list[Flowable]:
    return [
        Spacer(0, 6 * mm),
        styles.p(document.issuer, looks["issuer"]),
        Spacer(0, 3 * mm),
        styles.p(gettext("Certificate"), looks["kicker"]),
        styles.p(gettext("of completed training"), looks["lead"]),
        Spacer(0, 10 * mm),
        styles.p(gettext("This certifies that"), looks["lead"]),
        Spacer(0, 3 * mm),
        styles.p(document.holder, looks["holder"]),
        styles.p(document.organisation, looks["lead"]),
        Spacer(0, 7 * mm),
        styles.p(gettext("has completed the course"), looks["lead"]),
        Spacer(0, 2 * mm),
        styles.p(document.course, looks["course"]),
        styles.p(gettext("version %(version)s") % {"version": document.course_version}, looks["lead"]),
        Spacer(0, 8 * mm),
    ]


def _certificate_dates(document: CertificateDocument, styles: _Styles, width: float) -> Table:
    def cell(label: str, day: date) -> list[Paragraph]:
        return [styles.p(label, styles.small),
                styles.p(day.isoformat(), styles.body, bold=True),
                styles.p(_readable(day), styles.small)]

    table = Table([[cell(gettext("Issued"), document.issued), cell(gettext("Valid until"), document.valid_until)]],
                  colWidths=[width * 0.3] * 2)
    table.setStyle(TableStyle([*_plain_cells(styles.fonts),
                               ("LEFTPADDING", (0, 0), (-1, -1), 14),
                               ("LINEBEFORE", (1, 0), (1, 0), 0.5, RULE)]))
    return table


def _certificate_passed(document: CertificateDocument, styles: _Styles, looks: dict,
                        width: float) -> list[Flowable]:
    heading = styles.p(gettext("Assignments passed"), looks["heading"])
    if not document.passed:
        return [heading, _none(styles)]
    rows = [[styles.p(h, styles.cell_head) for h in (gettext("Assignment"), gettext("Result"))]]
    rows += [[styles.p(title, styles.cell), styles.p(figures, styles.cell)]
             for title, figures in document.passed]
    table = _table(rows, [width * 0.4, width * 0.45], styles.fonts)
    table.hAlign = "CENTER"
    return [heading, table]


def _certificate_verify(document: CertificateDocument, styles: _Styles, looks: dict,
                        width: float) -> Table:
    url_width = stringWidth(document.verify_url, styles.fonts.sans, looks["url"].fontSize)
    qr_column = min(max(QR_SIZE, url_width) + 12, width * 0.42)
    qr = [_qr_code(document.verify_url, styles.fonts),
          styles.p(document.verify_url, looks["url"])]
    text = [
        styles.p(gettext("Certificate code"), styles.small),
        styles.p(document.code, looks["code"]),
        Spacer(0, 3 * mm),
        styles.p(gettext("Verify at %(url)s") % {"url": document.verify_url}, styles.cell),
        Spacer(0, 1.5 * mm),
        styles.p(gettext("Scan the code or open the address to see whether this certificate is valid, "
                         "expired or revoked."), styles.small),
    ]
    table = Table([[qr, text]], colWidths=[qr_column, width * 0.92 - qr_column])
    table.setStyle(TableStyle([*_plain_cells(styles.fonts),
                               ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
                               ("LINEBEFORE", (1, 0), (1, 0), 0.5, RULE),
                               ("LEFTPADDING", (1, 0), (1, 0), 12)]))
    return table


def _certificate_border(canvas: Canvas, doc: Any) -> None:
    """A double rule around the page, inside the footer."""
    width, height = doc.pagesize
    canvas.saveState()
    canvas.setStrokeColor(ACCENT)
    canvas.setLineWidth(1.2)
    canvas.rect(BORDER, BORDER + 4 * mm, width - 2 * BORDER, height - 2 * BORDER - 4 * mm)
    canvas.setLineWidth(0.4)
    inner = BORDER + 1.5 * mm
    canvas.rect(inner, inner + 4 * mm, width - 2 * inner, height - 2 * inner - 4 * mm)
    canvas.restoreState()


def _height(flowables: Sequence[Flowable], width: float, height: float) -> float:
    return sum(f.wrap(width, height)[1] + f.getSpaceBefore() + f.getSpaceAfter()
               for f in flowables)


def certificate_pdf(document: CertificateDocument, *, page_size: str = "A4") -> bytes:
    """The certificate as a one-page PDF, on ``page_size`` "A4" or "letter"; its QR code
    encodes ``document.verify_url`` exactly. Raises ValueError for another page size."""
    width, height = _text_area(page_size, header=False)
    family = fonts()
    styles = _Styles(family)
    looks = _certificate_styles(styles)
    top = [
        *_status_note(document.status_note, styles, looks, width),
        *_certificate_heading(document, styles, looks),
        _certificate_dates(document, styles, width),
        *_certificate_passed(document, styles, looks, width),
    ]
    bottom = [_certificate_verify(document, styles, looks, width), Spacer(0, 4 * mm)]
    bottom_height = _height(bottom, width, height)
    room = height - _height(top, width, height) - bottom_height - 2
    if room >= MIN_GAP:
        # The verification block sits at the foot of the page, the rest a little above middle.
        content = [Spacer(0, room / 4), *top, Spacer(0, room * 3 / 4), *bottom]
    else:
        # A list too long for the page is shrunk rather than split (a certificate is one page);
        # the QR code keeps its size, so that a phone still reads it.
        shrunk = KeepInFrame(width, height - bottom_height - MIN_GAP - 2, top, mode="shrink")
        content = [shrunk, Spacer(0, MIN_GAP), *bottom]
    return _build(
        content, page_size=page_size, family=family,
        title=gettext("Certificate") + f" — {document.holder} — {document.course}",
        author=document.issuer,
        subject=gettext("%(course)s (%(version)s), certificate %(code)s") % {
            "course": document.course, "version": document.course_version, "code": document.code},
        footer=gettext("%(issuer)s · certificate %(code)s") % {"issuer": document.issuer, "code": document.code},
        header=False,
        on_page=_certificate_border,
    )
