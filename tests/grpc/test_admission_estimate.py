"""The wait a refused request is told (service.grpc.admission): per-method job times, and a
first-come-first-served replay of the admitted jobs."""

from __future__ import annotations

import pytest

from service.grpc.admission import DEFAULT_SECONDS, JobTimes, place_frees


def times(**seconds: float) -> JobTimes:
    found = JobTimes()
    for job, s in seconds.items():
        found.ended(job, s)
    return found


def test_a_long_train_on_one_worker_does_not_hold_back_the_short_calls() -> None:
    """One worker trains for minutes; the other serves 2 s plans: the queued plans end every
    2 s on it, so the first refusal waits about one plan, not the Train."""
    known = times(Train=300.0, PlanCell=2.0)
    running = [("Train", 60.0), ("PlanCell", 0.5)]
    queued = ["PlanCell"] * 8
    assert place_frees(known, 2, running, queued) == pytest.approx(1.5)
    waits = [place_frees(known, 2, running, queued, k) for k in range(4)]
    assert waits == pytest.approx([1.5, 3.5, 5.5, 7.5])


def test_a_method_has_its_own_time_and_newer_jobs_move_it() -> None:
    known = times(Train=300.0, PlanCell=2.0)
    known.ended("PlanCell", 4.0)
    assert known.of("PlanCell") == pytest.approx(0.8 * 2.0 + 0.2 * 4.0)
    assert known.of("Train") == 300.0
    assert known.of("Validate") == pytest.approx((300.0 + 2.4) / 2)  # unseen: the median
    assert JobTimes().of("Train") == DEFAULT_SECONDS


def test_an_overdue_job_is_taken_to_need_a_quarter_of_its_time_again() -> None:
    known = times(PlanCell=2.0)
    assert place_frees(known, 1, [("PlanCell", 10.0)], []) == pytest.approx(0.5)


def test_past_every_admitted_job_the_places_free_at_the_typical_rate() -> None:
    known = times(PlanCell=2.0)
    running = [("PlanCell", 0.0), ("PlanCell", 1.0)]
    assert place_frees(known, 2, running, [], 0) == pytest.approx(1.0)
    assert place_frees(known, 2, running, [], 1) == pytest.approx(2.0)
    assert place_frees(known, 2, running, [], 3) == pytest.approx(2.0 + 2 * 2.0 / 2)


def test_an_idle_worker_starts_the_first_queued_job_at_once() -> None:
    known = times(PlanCell=2.0)
    assert place_frees(known, 2, [("PlanCell", 0.0)], ["PlanCell"]) == pytest.approx(2.0)
