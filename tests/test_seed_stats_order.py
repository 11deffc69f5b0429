"""The spread over seeds does not depend on the order the runs come back in."""

import itertools

from nlsysid.replication.stats import seed_stats


def test_seed_stats_are_the_same_in_any_order():
    # three values whose float sum depends on the order of summation
    values = [7.29655446429944e-07, 1.75655620602559e-07, 0.008631789223498866]
    results = {
        tuple(seed_stats(list(p)).items()) for p in itertools.permutations(values)
    }
    assert len(results) == 1
