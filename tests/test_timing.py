"""The timing utility: spread over runs, and a target met only where the worst run meets it."""

from __future__ import annotations

from neuroplanner.timing import Timing, claim, machine, repeat


def test_a_duration_target_is_met_only_if_the_slowest_run_meets_it() -> None:
    t = Timing((40.0, 45.0, 48.0, 49.0, 72.0), "us")
    assert t.median == 48.0 and (t.low, t.high) == (40.0, 72.0)
    assert not t.meets(50.0) and t.meets(72.0)
    assert "NOT met (worst run 72" in claim("latency", t, 50.0)


def test_a_throughput_target_is_met_only_if_the_slowest_run_meets_it() -> None:
    t = Timing((3.4, 3.1, 2.9, 3.6, 3.3), "x", higher_is_better=True)
    assert t.worst == 2.9 and not t.meets(3.0) and t.meets(2.9)
    assert "met (worst run 2.9" in claim("ratio", t, 2.9)


def test_fewer_than_five_runs_claim_nothing() -> None:
    assert "not claimed" in claim("latency", Timing((1.0, 1.0), "us"), 5.0)


def test_repeat_counts_runs_on_the_given_clock_and_machine_names_cores_and_load() -> None:
    ticks = iter(range(100))
    t = repeat(lambda: None, runs=5, clock=lambda: float(next(ticks)))
    assert t.samples == (1.0,) * 5
    m = machine()
    assert m["cores"] >= 1 and len(m["load"]) == 3 and m["cpu"]
