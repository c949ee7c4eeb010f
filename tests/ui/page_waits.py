"""Waiting on the page's own state from the test side.

Playwright's `page.wait_for_function` polls with a predicate it builds by evaluating a string in
the page, which the dashboard's Content Security Policy (`script-src 'self'`, no unsafe-eval)
refuses whenever the first check fails and polling starts: such a wait passed on a quiet machine
and failed under load. `page.evaluate` goes through the DevTools protocol, which the policy
does not govern, so polling it from here waits the same way without weakening the policy."""

from __future__ import annotations

import time

from deadlines import seconds


def wait_for_js(page, expression: str, timeout_s: float = 30.0) -> None:
    """Until the JavaScript `expression` is truthy in the page (`timeout_s` for a quiet
    machine, scaled by TEST_TIME_FACTOR)."""
    limit = seconds(timeout_s)
    deadline = time.monotonic() + limit
    while not page.evaluate(expression):
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {limit:.0f} s waiting for {expression}")
        page.wait_for_timeout(50)
