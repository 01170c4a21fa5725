"""The page in a real browser: load it, submit through the form, see the entry ranked.

Headless Debian Chromium through Playwright (``executable_path``; no browser
download). Skips, saying why, when chromium or playwright is missing; CI
installs both.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import httpx
import pytest

from tests.leaderboard.lb_helpers import INSERT, make_docs, make_payload

CHROMIUM = os.environ.get("CONTACTBENCH_CHROMIUM") or shutil.which("chromium") or \
    "/usr/bin/chromium"
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--no-first-run"]


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory):
    """One headless Chromium for the module (start-up is the slow part), fresh profile."""
    if not Path(CHROMIUM).is_file():
        pytest.skip(f"chromium not found at {CHROMIUM} (apt-get install chromium, or set "
                    "CONTACTBENCH_CHROMIUM)")
    sync_api = pytest.importorskip("playwright.sync_api",
                                   reason="playwright is not installed (pip install playwright)")
    with sync_api.sync_playwright() as p:
        context = p.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("profile")), executable_path=CHROMIUM, headless=True,
            args=ARGS)
        try:
            yield context
        finally:
            context.close()


@pytest.fixture
def browser_page(browser):
    page = browser.new_page()
    yield page
    page.close()


def test_submit_through_the_form_and_see_the_entry_ranked(live_server, browser_page, tmp_path):
    url = live_server.url
    # IQM of six 0/1 rates = mean of the middle four once sorted.
    for method, rates in [("top", [1, 1, 1, 1, 1, 1]),     # 1.00
                          ("middle", [1, 1, 1, 1, 0, 0]),  # 0.75
                          ("bottom", [1, 0, 0, 0, 0, 0])]:  # 0.00
        r = httpx.post(f"{url}/api/submissions", json=make_payload(method, rates))
        assert r.status_code == 201, r.text

    files = []
    for i, doc in enumerate(make_docs(INSERT, [1, 1, 1, 0, 0, 0], policy_name="mine")):
        path = tmp_path / f"cond{i}.json"                  # 0.50: between middle and bottom
        path.write_text(json.dumps(doc))
        files.append(str(path))

    page = browser_page
    page.goto(f"{url}/env/Insert-v0")
    assert page.title().startswith("contactbench/Insert-v0")
    methods = page.locator("#board tr.entry td.method").all_inner_texts()
    assert methods == ["top", "middle", "bottom"]
    # The CI plot is there and decoded.
    assert page.locator("#plot").evaluate("img => img.complete && img.naturalWidth > 0")

    form = page.locator("#submit-form")
    form.locator("input[name=method]").fill("browser-entry")
    form.locator("input[name=url]").fill("https://example.org/mine")
    form.locator("input[name=results]").set_input_files(files)
    with page.expect_navigation():
        form.locator("button[type=submit]").click()

    assert "/env/Insert-v0?highlight=" in page.url
    methods = page.locator("#board tr.entry td.method").all_inner_texts()
    assert methods == ["top", "middle", "browser-entry", "bottom"]
    row = page.locator("#board tr.entry.highlight")
    assert row.count() == 1
    assert row.get_attribute("data-rank") == "3"
    assert row.locator("td.iqm").inner_text() == "0.500"
    assert row.locator("a").get_attribute("href") == "https://example.org/mine"
    assert "self-reported" in row.inner_text()


def test_form_error_is_shown_and_nothing_is_stored(live_server, browser_page, tmp_path):
    url = live_server.url
    path = tmp_path / "only-one.json"
    path.write_text(json.dumps(make_docs(INSERT, [1] * 6)[0]))
    page = browser_page
    page.goto(f"{url}/env/Insert-v0")
    form = page.locator("#submit-form")
    form.locator("input[name=method]").fill("one-condition")
    form.locator("input[name=results]").set_input_files([str(path)])
    with page.expect_navigation():
        form.locator("button[type=submit]").click()
    assert "must cover every condition" in page.locator("#error-message").inner_text()
    listed = httpx.get(f"{url}/api/entries", params={"env": INSERT}).json()["entries"]
    assert listed == []
