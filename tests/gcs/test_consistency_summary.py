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


# The distributions (bench/distribution.compare): found rates within 20 points, median τ within 25 %.

from hypothesis import given, strategies as st  # noqa: E402

from swarm_mission.bench.distribution import compare, markdown_row, quartiles  # noqa: E402


def test_distributions_agree_within_the_rule_and_not_outside_it():
    fast = runs(0.20, 0.30, 0.40, 0.50, None)  # 80 % found, median 0.35
    assert compare(runs(0.25, 0.35, 0.45, 0.30, None), fast)["within_acceptance"]
    slow = compare(runs(0.50, 0.60, 0.45, 0.70, None), fast)  # median 0.55: 1.57x
    assert not slow["within_acceptance"] and slow["median_tau_ratio"] > 1.25
    lost = compare(runs(0.30, None, None, 0.35, None), fast)  # 40 % found: 40 points apart
    assert not lost["within_acceptance"] and lost["found_points_apart"] == -40.0


def test_neither_side_finding_anything_agrees_and_one_side_finding_does_not():
    nothing = runs(None, None, None)
    assert compare(nothing, nothing)["within_acceptance"]
    assert compare(nothing, nothing)["mannwhitney_tau_p"] is None
    assert not compare(nothing, runs(0.3, 0.4, 0.5))["within_acceptance"]


def test_the_two_sample_tests_tell_a_shifted_distribution_from_the_same_one():
    base = [0.1 + 0.01 * i for i in range(20)]
    same = compare(runs(*base), runs(*base))
    shifted = compare(runs(*(t + 0.5 for t in base)), runs(*base))
    assert same["mannwhitney_tau_p"] > 0.9 and shifted["mannwhitney_tau_p"] < 0.001
    assert same["fisher_found_p"] == 1.0


@given(st.lists(st.floats(0.0, 10.0, allow_nan=False), min_size=1, max_size=40))
def test_quartiles_are_ordered_and_bracket_the_median(values):
    q1, q2, q3 = quartiles(values)
    assert min(values) <= q1 <= q2 <= q3 <= max(values)
    if len(values) % 2:  # an odd count's median is its middle value
        assert q2 == sorted(values)[len(values) // 2]


def test_the_docs_row_names_both_sides_and_the_verdict():
    row = markdown_row("case", compare(runs(0.3, 0.4), runs(0.3, 0.4, 0.35, 0.3, None)))  # 20 points apart
    assert row.startswith("| case | 2/2 | 4/5 | 0.350 [") and row.endswith("| yes |"), row
