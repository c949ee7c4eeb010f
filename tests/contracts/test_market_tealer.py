"""The TEAL static analyser baseline: Tealer's findings on the compiled approval program are the
committed ones, and every detector that fires has its explanation."""

from __future__ import annotations

import json

import pytest

from contracts.mapping_market import analyze


def test_tealer_is_the_pinned_version() -> None:
    """Tealer is a locked dev dependency: a missing or different one fails, never skips."""
    from importlib.metadata import version

    assert version("tealer") == analyze.TEALER_VERSION


@pytest.fixture(scope="module")
def summary() -> dict:
    return analyze.summarise(analyze.run_tealer())


@pytest.mark.slow
def test_findings_match_the_committed_baseline(summary: dict) -> None:
    baseline = json.loads(analyze.BASELINE.read_text())
    assert summary == baseline, (
        "tealer findings changed: review them, explain or fix each, then run "
        "`python -m contracts.mapping_market.analyze --update`"
    )


@pytest.mark.slow
def test_every_finding_is_explained_and_no_explanation_is_stale(summary: dict) -> None:
    flagged = {check for check, f in summary["findings"].items() if f["paths"]}
    assert analyze.unexplained(summary) == []
    assert set(analyze.EXPLAINED) == flagged


@pytest.mark.slow
def test_the_detectors_that_matter_for_an_app_find_nothing(summary: dict) -> None:
    """No inner transaction can close the app's account or an asset holding, and no method
    depends on a fixed group size."""
    for check in ("can-close-account", "can-close-asset", "group-size-check"):
        assert summary["findings"][check]["paths"] == 0
