"""``bench consistency``'s verdict (bench/consistency_bench.summarize): the consistency test's rule."""

from swarm_mission.bench.consistency_bench import summarize


def runs(*taus):
    return [{"found": t is not None, "tau": t} for t in taus]


def test_same_outcome_per_seed_and_medians_within_the_tolerance():
    assert summarize(runs(0.30, 0.20, 0.10), runs(0.25, 0.20, 0.15))["within_tolerance"]
    assert not summarize(runs(0.60, 0.50, 0.40), runs(0.25, 0.20, 0.15))["within_tolerance"]
    assert not summarize(runs(0.20, None, 0.10), runs(0.20, 0.20, 0.10))["within_tolerance"]  # a seed not found


def test_neither_finding_anything_is_agreement():
    """Both ran every seed to T_max (case2-drone's 3-robot stall with the literal optimizer)."""
    verdict = summarize(runs(None, None, None), runs(None, None, None))
    assert verdict["within_tolerance"] and verdict["tau_median_minus_fast"] is None
    assert not summarize(runs(None, 1.0, None), runs(None, None, None))["within_tolerance"]
