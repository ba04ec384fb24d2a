"""The whole story in a real browser: Debian's Chromium, driven by Playwright, against the LMS
as it runs (daphne, a job worker) and a headless station on autopilot, all started here.

1. The instructor changes a threshold in the admin and reads it on the assignment page.
2. The student, with the keyboard alone, passes the theory quiz, starts the assignment on the
   station, watches the live panel, reads the outcome and "verified", downloads the attempt
   report and the certificate (a quiz and one verified pass complete the course).
3. Anyone, logged out, opens the certificate's QR link: valid; the instructor revokes it:
   revoked.
4. The company admin filters the records and downloads the CSV and the ZIP, which hold it.
5. The instructor's monitor shows the station busy during the attempt, free after it.

Every main page of each role passes axe-core with no serious or critical violation. A failure
leaves traces, screenshots and the logs in ``test-artifacts/e2e/`` (``tests/e2e/browser.py``).
The server keeps its records in a SQLite file of the test and uses the in-memory channel layer,
whatever the suite's run (``scripts/run_tests.py`` runs this test in the first run only).
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import uuid
import zipfile
from pathlib import Path

import pypdfium2
import pytest
import zxingcpp
from playwright.sync_api import Page, expect
from playwright.sync_api import TimeoutError as PlaywrightTimeout
from pypdf import PdfReader

from tests.e2e.browser import AccessibilityLog, activate, click_through, follow, tab_to
from tests.live_server import ROOT, daphne, job_worker

pytestmark = pytest.mark.slow

# Seconds a step that waits on the station or the job worker may take on a busy machine.
STATION_WAIT_S = 180
NEW_THRESHOLD_M = 0.4


class Lms:
    """The LMS on loopback with a job worker and one autopilot station, and its world."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp = tmp_path
        self.env = {k: v for k, v in os.environ.items() if k not in ("DATABASE_URL", "REDIS_URL", "DJANGO_SETTINGS_MODULE")}
        self.env.update(DJANGO_SETTINGS_MODULE="lms.settings", DEBUG="1", SOE_DATA_DIR=str(tmp_path / "server"),
                        SECRET_KEY="browser-e2e-" + uuid.uuid4().hex * 2, ALLOWED_HOSTS="127.0.0.1",
                        SOE_STORE_DIR=str(tmp_path / "server-store"), STATION_HEARTBEAT_S="1",
                        PYTHONFAULTHANDLER="1")
        made = subprocess.run([sys.executable, "-m", "tests.e2e.browser_world", str(tmp_path),
                               self.env["SOE_STORE_DIR"]], cwd=ROOT, env=self.env, capture_output=True,
                              text=True, timeout=300)
        assert made.returncode == 0, made.stderr
        self.world = json.loads(made.stdout.strip().splitlines()[-1])
        self.logs = [tmp_path / "daphne.log", tmp_path / "worker.log", tmp_path / "station.log"]

    @contextlib.contextmanager
    def running(self):
        with contextlib.ExitStack() as stack:
            self.port = stack.enter_context(daphne(self.env, self.logs[0]))
            stack.enter_context(job_worker(self.env, self.logs[1]))
            stack.enter_context(self._station())
            yield self

    @contextlib.contextmanager
    def _station(self):
        env = {k: v for k, v in os.environ.items() if k != "SOE_STORE_DIR"}
        with open(self.logs[2], "w") as log:
            station = subprocess.Popen(
                [sys.executable, "-m", "simulator", "station", "--server", self.url,
                 "--key-file", str(self.tmp / "station.key"), "--device", "autopilot", "--headless",
                 "--data-dir", str(self.tmp / "station")],
                cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            yield station
        finally:
            station.send_signal(signal.SIGTERM)
            try:
                station.wait(timeout=60)
            except subprocess.TimeoutExpired:
                station.kill()
                raise
        assert station.returncode == 0, self.logs[2].read_text()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def person(self, role: str) -> dict:
        return self.world["people"][role]

    def assert_no_tracebacks(self) -> None:
        for log in self.logs:
            assert "Traceback" not in log.read_text(), f"{log.name}:\n{log.read_text()[-4000:]}"


def log_in(page: Page, lms: Lms, role: str) -> None:
    """Log in with the mouse, as most people do."""
    person = lms.person(role)
    page.goto(f"{lms.url}/login/")
    page.get_by_label("Username").fill(person["username"])
    page.get_by_label("Password").fill(person["password"])
    page.get_by_role("button", name="Log in").click()
    expect(page.get_by_role("heading", name=f"Welcome, {person['name']}")).to_be_visible()


def download(page: Page, press) -> bytes:
    """The file that ``press()`` (a click or a key) makes the browser download."""
    with page.expect_download() as made:
        press()
    return Path(made.value.path()).read_bytes()


def open_pdf(page: Page, press) -> bytes:
    """The PDF that ``press()`` opens in the browser's viewer (it is served inline); then back
    to the page it was opened from. The bytes are fetched again with the same cookies: the
    viewer keeps the response's body from the page."""
    with page.expect_response(lambda r: r.headers.get("content-type", "").startswith("application/pdf")) as made:
        press()
    assert made.value.ok, made.value.status
    data = page.context.request.get(made.value.url).body()
    page.go_back()
    return data


def pdf_text(data: bytes) -> str:
    reader = PdfReader(io.BytesIO(data))
    assert len(reader.pages) >= 1
    return "\n".join(page.extract_text() for page in reader.pages)


def qr_codes(pdf: bytes) -> list[str]:
    image = pypdfium2.PdfDocument(pdf)[0].render(scale=3.0).to_pil()
    return [code.text for code in zxingcpp.read_barcodes(image)]


def reload_until(page: Page, target, timeout_s: float) -> None:
    """Reload the page until ``target`` shows (what a job worker makes appears on the next load)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            target.wait_for(state="visible", timeout=2_000)
            return
        except PlaywrightTimeout:
            assert time.monotonic() < deadline, f"{target} did not show on {page.url} in {timeout_s:g} s"
            page.reload()


class Clock:
    """Prints how long the test took to reach each step (shown with a failure's output)."""

    def __init__(self) -> None:
        self.start = time.monotonic()

    def __call__(self, step: str) -> None:
        print(f"[{time.monotonic() - self.start:6.1f} s] {step}", flush=True)


def station_state(monitor: Page, name: str):
    return monitor.get_by_role("row").filter(has=monitor.get_by_role("rowheader", name=name)).locator(
        '[data-cell="state"] .badge')


# What the attempt page's live panel showed, one list per item, each change appended; kept in
# the tab's sessionStorage (under LIVE_SEEN), so that it outlives the page's reload at the end.
LIVE_SEEN = "soe-e2e-live-seen"
LIVE_RECORDER = """
document.addEventListener("DOMContentLoaded", () => {
  const panel = document.getElementById("live-panel");
  if (!panel) { return; }
  const items = {clock: "#live-time-left", link: "#live-link .badge",
                 state: "#live-requirements [data-state] .badge"};
  const note = () => {
    const seen = JSON.parse(sessionStorage.getItem(KEY) || "{}");
    for (const [name, selector] of Object.entries(items)) {
      const element = panel.querySelector(selector);
      const text = element ? element.textContent.trim() : "";
      const list = seen[name] || (seen[name] = []);
      if (text && list[list.length - 1] !== text) { list.push(text); }
    }
    sessionStorage.setItem(KEY, JSON.stringify(seen));
  };
  new MutationObserver(note).observe(panel, {subtree: true, childList: true, characterData: true});
  note();
});
""".replace("KEY", json.dumps(LIVE_SEEN))


def test_the_whole_story_in_a_browser(tmp_path, browsers):
    step = Clock()
    lms = Lms(tmp_path)
    step("the world is built")
    browsers.keep(*lms.logs)
    axe = AccessibilityLog()
    world = lms.world
    course, assignment, station = world["course"], world["assignment"], world["station"]
    student = lms.person("student")

    with lms.running():
        step("the server, the worker and the station are started")
        anyone = browsers.context("anyone").new_page()
        anyone.goto(lms.url)
        axe.check(anyone, "home, logged out")
        click_through(anyone, anyone.get_by_role("main").get_by_role("link", name="Log in"))
        axe.check(anyone, "login")

        step("1. The instructor changes a threshold in the admin and reads it on the assignment page")
        instructor = browsers.context("instructor")
        monitor = instructor.new_page()
        log_in(monitor, lms, "instructor")
        axe.check(monitor, "instructor's home")
        monitor.goto(f"{lms.url}/admin/assignments/assignment/{assignment['id']}/change/")
        value = monitor.locator("#id_requirements-0-value")
        expect(value).to_have_value("0.5")
        value.fill(f"{NEW_THRESHOLD_M:g}")
        monitor.get_by_role("button", name="Save", exact=True).click()
        expect(monitor.locator(".messagelist")).to_contain_text("was changed successfully")
        monitor.goto(f"{lms.url}/courses/{course['id']}/assignments/{assignment['id']}/")
        expect(monitor.get_by_text(f"Distance the nozzle travelled: at least {NEW_THRESHOLD_M:g} m")).to_be_visible()
        axe.check(monitor, "assignment page, instructor's preview")
        step("5. (from here on) the instructor watches the monitor")
        click_through(monitor, monitor.get_by_role("navigation", name="Main").get_by_role("link", name="Monitor"))
        expect(station_state(monitor, station["name"])).to_have_text("Online, free", timeout=STATION_WAIT_S * 1000)
        axe.check(monitor, "monitor")

        step("2. The student, with the keyboard alone")
        page = browsers.context("student").new_page()
        page.goto(f"{lms.url}/login/")
        page.keyboard.type(student["username"])  # the username field has the focus on arrival
        page.keyboard.press("Tab")
        page.keyboard.type(student["password"])
        page.keyboard.press("Enter")
        expect(page.get_by_role("heading", name=f"Welcome, {student['name']}")).to_be_visible()
        page.add_init_script(LIVE_RECORDER)
        axe.check(page, "student's home")
        activate(page, page.get_by_role("link", name="Skip to content"))
        follow(page, page.get_by_role("main").get_by_role("link", name=course["title"]))
        expect(page.get_by_role("heading", name=course["title"], level=1)).to_be_visible()
        axe.check(page, "course page")

        follow(page, page.get_by_role("link", name="The final test"))
        axe.check(page, "final test, before starting")
        follow(page, page.get_by_role("button", name="Start the final test"))
        right = page.get_by_role("radio", name=world["quiz"]["right_answer"])
        tab_to(page, page.get_by_role("radio").first)
        page.keyboard.press("Space")
        for _ in range(3):  # the options come shuffled: arrow down to the right one
            if right.is_checked():
                break
            page.keyboard.press("ArrowDown")
        expect(right).to_be_checked()
        axe.check(page, "final test paper")
        follow(page, page.get_by_role("button", name="Submit answers"))
        expect(page.get_by_role("heading", name="Your last score: 100 %")).to_be_visible()
        axe.check(page, "final test, scored")

        follow(page, page.get_by_role("link", name="Back to the course"))
        follow(page, page.get_by_role("link", name=assignment["title"]))
        expect(page.get_by_text(f"Distance the nozzle travelled: at least {NEW_THRESHOLD_M:g} m")).to_be_visible()
        axe.check(page, "assignment page")
        chooser = page.get_by_label("Station")
        tab_to(page, chooser)
        expect(chooser.locator("option:checked")).to_have_text(f"{station['name']} (online)")
        follow(page, page.get_by_role("button", name="Start on this station"))
        expect(page.get_by_text(f"Attempt launched on {station['name']}")).to_be_visible()
        attempt_url = page.url
        assert re.fullmatch(rf"{re.escape(lms.url)}/attempts/\d+/", attempt_url), attempt_url

        step("5. The monitor shows the station busy with the student's attempt")
        expect(station_state(monitor, station["name"])).to_have_text("Busy")
        expect(monitor.get_by_role("row").filter(has_text=station["name"])).to_contain_text(student["name"])

        step("2. The live panel follows the session")
        panel = page.locator("#live-panel")
        expect(panel.locator("#live-link .badge")).to_have_text("live", timeout=STATION_WAIT_S * 1000)
        state = panel.locator("#live-requirements [data-state] .badge")
        expect(state).not_to_have_text("no data yet", timeout=STATION_WAIT_S * 1000)
        expect(panel.get_by_role("row").nth(1)).to_contain_text(f"at least {NEW_THRESHOLD_M:g} m")
        axe.check(page, "attempt page, live panel", within="#live-panel")  # before the page reloads itself

        step("The session ends; the page loads the outcome, then the verification's")
        expect(page.get_by_role("heading", name="Passed — score 100")).to_be_visible(timeout=STATION_WAIT_S * 1000)
        verified = page.get_by_text("Verified: the server replayed the session")
        reload_link = page.get_by_role("link", name="Reload the page to see the outcome.")
        step("the outcome is shown")
        verified.or_(reload_link).wait_for(timeout=STATION_WAIT_S * 1000)
        if reload_link.is_visible():
            follow(page, reload_link)
        expect(verified).to_be_visible()
        expect(page.locator("#attempt-status")).to_have_text("Verified")
        seen = page.evaluate("key => JSON.parse(sessionStorage.getItem(key) || '{}')", LIVE_SEEN)
        assert "live" in seen.get("link", []), seen
        clock = [int(m) * 60 + int(s) for m, s in (re.fullmatch(r"(\d+):(\d\d)", text).groups()
                                                   for text in seen.get("clock", []) if text != "—")]
        assert len(clock) >= 3 and clock == sorted(clock, reverse=True), seen  # frames kept coming
        assert seen.get("state", [])[-1:] == ["✔ met"], seen  # the requirement turned met live
        axe.check(page, "attempt page, verified")

        step("5. ... and the monitor shows it free again")
        expect(station_state(monitor, station["name"])).to_have_text("Online, free")

        report = pdf_text(download(page, lambda: activate(
            page, page.get_by_role("link", name="Download the attempt report (PDF, A4)"))))
        assert assignment["title"] in report and student["name"] in report

        follow(page, page.get_by_role("navigation", name="Main").get_by_role("link", name="Certificates"))
        mine = page.get_by_role("row").filter(has_text=course["title"])
        reload_until(page, mine, STATION_WAIT_S)
        expect(mine).to_contain_text("Valid")
        code = mine.locator("code").text_content().strip()
        assert re.fullmatch(r"[A-Z2-7]{4}(-[A-Z2-7]{4}){4}", code), code
        axe.check(page, "my certificates")
        certificate = open_pdf(page, lambda: activate(page, mine.get_by_role("link", name="PDF (A4)")))
        assert code in pdf_text(certificate) and student["name"] in pdf_text(certificate)
        [qr_link] = qr_codes(certificate)
        assert qr_link == f"{lms.url}/verify/{code}", qr_link
        follow(page, mine.get_by_role("link", name=course["title"]))
        expect(page.get_by_role("heading", name=course["title"], level=1)).to_be_visible()
        axe.check(page, "certificate page, holder")
        follow(page, page.get_by_role("link", name="Results"))
        axe.check(page, "student's results")
        follow(page, page.get_by_role("button", name="Log out"))
        expect(page.get_by_role("heading", name="Shotcrete operator training")).to_be_visible()

        step("3. Anyone, logged out, follows the QR code")
        anyone.goto(qr_link)
        expect(anyone.locator("#verdict")).to_have_text("Valid")
        expect(anyone.get_by_role("main")).to_contain_text(student["name"])
        axe.check(anyone, "verification page")
        desk = instructor.new_page()
        desk.goto(f"{lms.url}/certificates/{code}/")
        axe.check(desk, "certificate page, instructor")
        desk.get_by_label("Reason for revoking").fill("Sprayed without the crew's safety check.")
        desk.get_by_role("button", name="Revoke this certificate").click()
        expect(desk.locator("main .badge").first).to_have_text(re.compile(r"^Revoked on "))
        anyone.reload()
        expect(anyone.locator("#verdict")).to_have_text(re.compile(r"^Revoked on \d{1,2} \w+ \d{4}$"))

        step("The instructor's other main pages")
        desk.goto(f"{lms.url}/courses/{course['id']}/roster/")
        expect(desk.get_by_role("main")).to_contain_text(student["name"])
        axe.check(desk, "course roster")
        click_through(desk, desk.get_by_role("navigation", name="Main").get_by_role("link", name="Results"))
        axe.check(desk, "instructor's results")
        desk.goto(attempt_url)
        expect(desk.get_by_role("heading", name="Statistics")).to_be_visible()
        axe.check(desk, "attempt review, instructor")
        click_through(desk, desk.get_by_role("navigation", name="Main").get_by_role("link", name="Certificates"))
        axe.check(desk, "certificates of my organisation, instructor")

        step("4. The company admin filters the records and downloads the CSV and the ZIP")
        admin = browsers.context("company_admin").new_page()
        log_in(admin, lms, "company_admin")
        axe.check(admin, "company admin's home")
        click_through(admin, admin.get_by_role("navigation", name="Main").get_by_role("link", name="Organisation"))
        expect(admin.get_by_role("main")).to_contain_text(student["name"])
        axe.check(admin, "organisation")
        click_through(admin, admin.get_by_role("navigation", name="Main").get_by_role("link", name="Records"))
        admin.get_by_label("Course").select_option(label=course["title"])
        admin.get_by_label("Status").select_option(label="Revoked")
        admin.get_by_label("Person").select_option(label=f"{student['name']} ({student['username']})")
        click_through(admin, admin.get_by_role("button", name="Show"))
        rows = admin.get_by_role("table").last.get_by_role("row")
        expect(rows).to_have_count(2)  # the header and the student's certificate
        expect(rows.nth(1)).to_contain_text(code)
        axe.check(admin, "records, filtered")

        table = download(admin, admin.get_by_role("button", name="CSV", exact=True).click)
        [row] = list(csv.DictReader(io.StringIO(table.decode("utf-8-sig"))))
        assert (row["code"], row["holder_name"], row["status"], row["course"]) == (
            code, student["name"], "revoked", course["title"])
        assert row["verify_url"] == qr_link
        bundle = zipfile.ZipFile(io.BytesIO(download(
            admin, admin.get_by_role("button", name="ZIP of certificate PDFs").click)))
        assert f"certificates/{code}.pdf" in bundle.namelist()
        assert code in pdf_text(bundle.read(f"certificates/{code}.pdf"))
        [listed] = list(csv.DictReader(io.StringIO(bundle.read("manifest.csv").decode("utf-8-sig"))))
        assert (listed["code"], listed["file"]) == (code, f"certificates/{code}.pdf")
        click_through(admin, admin.get_by_role("navigation", name="Main").get_by_role("link", name="Certificates"))
        axe.check(admin, "certificates of my organisation, company admin")

    lms.assert_no_tracebacks()
    axe.assert_clean()
