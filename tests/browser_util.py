"""Shared pieces of the real-browser tests (``test_view``, ``test_notebook_browser``): Debian's chromium driven by
Playwright, WebGL2 on SwiftShader, every request that leaves this machine answered locally with a 404, and the page's
console errors kept for the test to judge."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
"""Debian's chromium (``make install`` adds it); Playwright's own browser download is never used."""

LAUNCH_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", "--no-sandbox",
               "--disable-background-networking", "--disable-component-update", "--no-first-run",
               "--disable-background-timer-throttling", "--disable-renderer-backgrounding",
               "--disable-backgrounding-occluded-windows"]
"""WebGL2 on SwiftShader (no GPU here), no background calls of the browser itself, and no throttling of the page's
timers and frames when chromium thinks it is in the background (a headless page has no window to be in front)."""

NO_CHROMIUM = f"Debian's chromium is not installed at {CHROMIUM} (make install adds it)"


def have_chromium() -> bool:
    return Path(CHROMIUM).exists()


def launch(pw):
    """A headless chromium of a ``sync_playwright()`` context."""
    return pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=LAUNCH_ARGS)


def block_external(page, allowed: tuple[str, ...] = ("http://localhost:",)) -> list[str]:
    """Answer every request of ``page`` whose URL starts with none of ``allowed`` with a local 404 (the pages'
    optional internet requests: fonts, telemetry, version checks); pass the rest. Returns the list of the answered
    URLs, filled as the page runs."""
    blocked: list[str] = []

    def route(r):
        if not r.request.url.startswith(allowed):
            blocked.append(r.request.url)
            r.fulfill(status=404, body="")
        else:
            r.continue_()

    page.route("**/*", route)
    return blocked


@dataclass(frozen=True)
class PageError:
    """A console error (``kind`` "console") or an uncaught exception of the page (``kind`` "pageerror"); ``url`` is
    where the console says it came from (for a failed resource: the resource's URL)."""

    kind: str
    text: str
    url: str = ""


def collect_errors(page) -> list[PageError]:
    """Start collecting the console errors and uncaught exceptions of ``page``; returns the list, filled as the page
    runs."""
    errors: list[PageError] = []

    def on_console(m):
        if m.type == "error":
            errors.append(PageError("console", m.text, (m.location or {}).get("url", "")))

    page.on("console", on_console)
    page.on("pageerror", lambda e: errors.append(PageError("pageerror", str(e))))
    return errors


def artifact_path(name: str, tmp_path: Path) -> Path:
    """Where a test keeps a file for people to look at: ``$GFLAB_TEST_ARTIFACTS/name``, else the test's temp
    folder."""
    p = Path(os.environ.get("GFLAB_TEST_ARTIFACTS", tmp_path)) / name
    p.parent.mkdir(parents=True, exist_ok=True)
    return p
