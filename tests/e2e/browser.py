"""Driving Debian's Chromium with Playwright: browser contexts that keep a trace, failure
artefacts, the axe-core accessibility check and keyboard-only moves.

Chromium is the system's (``/usr/bin/chromium``, or ``SOE_CHROMIUM``): ``scripts/test.sh``
installs the Debian package when it is missing, and Playwright downloads no browser of its own.
Axe-core comes inside the ``axe-playwright-python`` package; nothing is fetched at test time.
"""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

from axe_playwright_python.sync_playwright import Axe
from playwright.sync_api import BrowserContext, Locator, Page, sync_playwright

from tests.live_server import ROOT

CHROMIUM = Path(os.environ.get("SOE_CHROMIUM", "/usr/bin/chromium"))
# The impacts that fail a page (axe-core's scale: minor, moderate, serious, critical).
FAILING_IMPACTS = ("serious", "critical")
# Enough Tab presses to cross any page of the LMS.
MAX_TABS = 80


def artifacts_dir(test_name: str) -> Path:
    """Where a failed browser test leaves its traces, screenshots and logs:
    ``test-artifacts/e2e/<test>/`` in the checkout, or under ``SOE_E2E_ARTIFACTS``."""
    root = Path(os.environ.get("SOE_E2E_ARTIFACTS", ROOT / "test-artifacts" / "e2e"))
    return root / re.sub(r"[^A-Za-z0-9_.-]", "_", test_name)


class Browsers:
    """One Chromium; a browser context per person, each recording a Playwright trace."""

    def __init__(self) -> None:
        assert CHROMIUM.is_file(), (f"no Chromium at {CHROMIUM}: scripts/test.sh installs Debian's "
                                    "chromium package (or set SOE_CHROMIUM)")
        self.contexts: dict[str, BrowserContext] = {}
        self.kept: list[Path] = []
        self.notes: list[str] = []

    def __enter__(self) -> Browsers:
        self._playwright = sync_playwright().start()
        try:
            self.browser = self._playwright.chromium.launch(executable_path=str(CHROMIUM))
        except BaseException:
            self._playwright.stop()
            raise
        return self

    def __exit__(self, *exc) -> None:
        try:
            for context in self.contexts.values():
                context.close()
            self.browser.close()
        finally:
            self._playwright.stop()

    def context(self, name: str, **options) -> BrowserContext:
        """A fresh browser context (no cookies) named ``name`` in the artefacts."""
        context = self.browser.new_context(accept_downloads=True, **options)
        context.set_default_timeout(15_000)
        context.tracing.start(name=name, screenshots=True, snapshots=True, sources=False)
        self.contexts[name] = context
        return context

    def keep(self, *paths: Path) -> None:
        """Files (server and station logs) to copy into the artefacts if the test fails."""
        self.kept.extend(paths)

    def save(self, folder: Path) -> None:
        """Every context's trace (``<name>-trace.zip``, open it with ``playwright show-trace``),
        a screenshot of each open page and the kept files, into ``folder``."""
        if folder.exists():
            shutil.rmtree(folder)
        folder.mkdir(parents=True)
        for name, context in self.contexts.items():
            for number, page in enumerate(context.pages, 1):
                try:
                    page.screenshot(path=folder / f"{name}-{number}.png", full_page=True, timeout=10_000)
                except Exception as error:  # a page that cannot be drawn any more still has its trace
                    self.notes.append(f"{name}-{number}: no screenshot ({error})")
            context.tracing.stop(path=folder / f"{name}-trace.zip")
        for path in self.kept:
            for file in sorted(path.parent.glob(path.name)):
                shutil.copy(file, folder / file.name)
        if self.notes:
            (folder / "notes.txt").write_text("\n".join(self.notes) + "\n")


class AccessibilityLog:
    """The axe-core check of each page a test visits; failing impacts are collected, so that a
    run lists every page's problems at once (``assert_clean`` at the end)."""

    def __init__(self) -> None:
        self.axe = Axe()
        self.checked: list[str] = []
        self.problems: list[str] = []
        self.seconds = 0.0

    def check(self, page: Page, label: str, *, within: str | None = None) -> None:
        """Check the page, or only the part that the CSS selector ``within`` picks."""
        began = time.monotonic()
        results = self.axe.run(page, context=within)
        self.seconds += time.monotonic() - began
        self.checked.append(label)
        for violation in results.response["violations"]:
            if violation["impact"] in FAILING_IMPACTS:
                targets = "; ".join(" ".join(node["target"]) for node in violation["nodes"][:5])
                self.problems.append(f"{label} ({page.url}): {violation['id']} ({violation['impact']}): "
                                     f"{violation['help']} — {targets}")

    def assert_clean(self) -> None:
        print(f"axe-core checked {len(self.checked)} pages in {self.seconds:.1f} s", flush=True)
        assert not self.problems, "accessibility problems:\n" + "\n".join(self.problems)


# A JavaScript function: how an element shows that it has the focus, or null.
_FOCUS_SHOWN = """const focusShown = (element) => {
    const style = getComputedStyle(element);
    if (style.outlineStyle !== "none" && parseFloat(style.outlineWidth) > 0) {
        return "outline " + style.outlineStyle + " " + style.outlineWidth;
    }
    return style.boxShadow !== "none" ? "box-shadow " + style.boxShadow : null;
};
"""
# Where the focus is after a key press: on ``target``, on the page itself, and how it shows.
_FOCUS_NOW = _FOCUS_SHOWN + """(target) => {
    const element = document.activeElement;
    return {onTarget: element === target, onPage: element === document.body || element === null,
            shown: element ? focusShown(element) : null,
            element: element ? element.outerHTML.slice(0, 160) : ""};
}"""


def tab_to(page: Page, target: Locator, *, reverse: bool = False) -> None:
    """Press Tab (Shift+Tab with ``reverse``) until ``target`` has the focus, as a keyboard user
    does, and check that every element the focus lands on shows it; fails if Tab never reaches
    ``target``."""
    target.wait_for(state="visible")
    key = "Shift+Tab" if reverse else "Tab"
    for _ in range(MAX_TABS):
        page.keyboard.press(key)
        now = target.evaluate(_FOCUS_NOW)
        assert now["onPage"] or now["shown"], f"on {page.url}, {now['element']} has the focus but does not show it"
        if now["onTarget"]:
            return
    raise AssertionError(f"{key} never reached {target} on {page.url}")


def activate(page: Page, target: Locator, key: str = "Enter") -> None:
    """Tab to ``target`` and press ``key`` on it."""
    tab_to(page, target)
    page.keyboard.press(key)


def follow(page: Page, target: Locator, key: str = "Enter") -> None:
    """Tab to a link or a submit button, press ``key`` on it, and wait for the page it loads."""
    with page.expect_navigation():
        activate(page, target, key)


def click_through(page: Page, target: Locator) -> None:
    """Click a link or a submit button with the mouse and wait for the page it loads."""
    with page.expect_navigation():
        target.click()
