"""Driving the system's headless Chromium through Playwright: page checks and screenshots.

Playwright's Python package is used with ``executable_path``: it never downloads a browser.
The browser is ``$STARSPLUS_CHROMIUM`` or Debian's ``/usr/bin/chromium``. Each launch uses a fresh
temporary profile and no background networking, so a test run is the same on every machine.
Playwright is imported only when a page is opened.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

from starsplus.errors import StarsError

if TYPE_CHECKING:
    from playwright.sync_api import ConsoleMessage, Page

ENV_VAR = "STARSPLUS_CHROMIUM"
LAUNCH_ARGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync")
#: Console messages of a failed resource load (an offline map tile): a network outcome, not a page error.
_RESOURCE_FAILURE = "Failed to load resource"

Action = Callable[..., object] | str


def chromium_path() -> str | None:
    """The Chromium executable: ``$STARSPLUS_CHROMIUM``, else ``/usr/bin/chromium`` or ``chromium`` on PATH."""
    env = os.environ.get(ENV_VAR)
    if env:
        return env if Path(env).is_file() else None
    for cand in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if cand and Path(cand).is_file():
            return cand
    return None


def unavailable() -> str | None:
    """Why pages cannot be opened here (to skip a test with the reason), or None when they can."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package is not installed (pip install playwright; no browser download needed)"
    if chromium_path() is None:
        return f"Chromium not found: install Debian's chromium package or set {ENV_VAR}"
    return None


def _is_page_error(msg: ConsoleMessage) -> bool:
    return msg.type == "error" and not msg.text.startswith(_RESOURCE_FAILURE)


@contextmanager
def open_page(html_path: str | Path, width: int = 1280, height: int = 800, timeout_s: float = 30.0,
              offline: bool = False) -> Iterator[tuple[Page, list[str]]]:
    """Open a local HTML file in headless Chromium.

    Parameters
    ----------
    html_path : str or Path
        The page, opened from its ``file://`` URL.
    width, height : int
        Viewport, CSS pixels.
    timeout_s : float
        Default timeout of every Playwright wait, seconds.
    offline : bool
        Abort every request that is not for a local file, as if there were no network (a test
        then sees the same page on every machine).

    Yields
    ------
    (page, errors)
        The Playwright ``Page`` (loaded), and the list that collects the page's uncaught exceptions
        and console errors as they happen (failed resource loads, such as map tiles offline,
        are not errors).

    Raises
    ------
    StarsError
        When Playwright or Chromium is missing, or the file does not exist.
    """
    reason = unavailable()
    if reason:
        raise StarsError(reason, source="browser")
    path = Path(html_path).resolve()
    if not path.is_file():
        raise StarsError("no such HTML file", source=str(path))
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), headless=True, args=list(LAUNCH_ARGS))
        try:
            page = browser.new_page(viewport={"width": width, "height": height})
            page.set_default_timeout(timeout_s * 1000)
            if offline:
                page.route(lambda url: not url.startswith(("file:", "data:", "blob:")), lambda route: route.abort())
            page.on("pageerror", lambda exc: errors.append(f"uncaught exception: {exc}"))
            page.on("console", lambda msg: errors.append(f"console error: {msg.text}") if _is_page_error(msg) else None)
            page.goto(path.as_uri(), wait_until="load")
            yield page, errors
        finally:
            browser.close()


def screenshot(html_path: str | Path, png_path: str | Path, width: int = 1280, height: int = 800,
               wait_js: str | None = None, actions: Sequence[Action] | None = None,
               offline: bool = False) -> list[str]:
    """Write a PNG of a local HTML page as headless Chromium shows it.

    Parameters
    ----------
    html_path, png_path : str or Path
        The page and the screenshot to write (its folder is created).
    width, height : int
        Viewport, CSS pixels.
    wait_js : str, optional
        A JavaScript expression to wait for (truthy) before anything else, e.g.
        ``"document.body.dataset.ready === '1'"``.
    actions : sequence, optional
        Run in order before the shot: a string is evaluated as JavaScript in the page, a callable
        is called with the Playwright ``Page`` (to click, wait, scroll...).
    offline : bool
        Block the network, as in :func:`open_page`.

    Returns
    -------
    list of str
        The page errors seen (uncaught exceptions, console errors), empty when all went well.
    """
    out = Path(png_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open_page(html_path, width=width, height=height, offline=offline) as (page, errors):
        if wait_js:
            page.wait_for_function(wait_js)
        for act in actions or ():
            if isinstance(act, str):
                page.evaluate(act)
            else:
                act(page)
        page.screenshot(path=str(out))
        return list(errors)
