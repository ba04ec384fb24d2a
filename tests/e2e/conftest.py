"""Fixtures of the end-to-end tests: a real Chromium, and what it leaves behind when a test fails."""

from __future__ import annotations

import pytest

from tests.e2e.browser import Browsers, artifacts_dir


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    """Keep each phase's report on the test item, so that a fixture can tell whether it failed."""
    report = yield
    setattr(item, f"report_{report.when}", report)
    return report


@pytest.fixture
def browsers(request):
    """Debian's Chromium driven by Playwright: ``browsers.context(name)`` opens a browser context
    (a person's own cookies) that records a trace. When the test fails, every context's trace
    and a screenshot of each of its pages, and the files handed to ``browsers.keep``, go to
    ``artifacts_dir(test)``."""
    with Browsers() as made:
        yield made
        failed = any(getattr(request.node, f"report_{when}", None) is not None
                     and getattr(request.node, f"report_{when}").failed for when in ("setup", "call"))
        if failed:
            made.save(artifacts_dir(request.node.name))
