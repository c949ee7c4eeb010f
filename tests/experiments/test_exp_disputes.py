"""experiments.disputes: the market's rule scaled to k, and a bad argument's one-line error."""

from __future__ import annotations

from experiments.disputes import main, market_needed


def test_the_market_rule_scales_seven_of_eight() -> None:
    assert [market_needed(k) for k in (1, 2, 4, 8, 16, 32)] == [1, 2, 4, 7, 14, 28]


def test_a_bad_mix_count_is_one_error_line(capsys) -> None:
    assert main(["--mixes", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --mixes must be at least 1"]
