"""Reruns reproduce: a job's numbers do not depend on what ran before it in the process.

Hydra's joblib launcher reuses each worker process for many jobs, and which jobs a worker
gets depends on timing; so a job must leave no state behind (thread counts, thread limits,
torch flags) that changes the next one's arithmetic.
"""

from __future__ import annotations

import numpy as np
import threadpoolctl
import torch

from nlsysid.blas_threads import one_blas_thread
from nlsysid.identify.n3arx.torch_setup import fit_context
from nlsysid.identify.sindy.refine import search

FILLS = (np.nan, np.inf, 1e300, -3.0)


def _thread_state() -> tuple:
    blas = sorted(
        (d["filepath"], d["num_threads"]) for d in threadpoolctl.threadpool_info()
    )
    return (
        blas,
        torch.get_num_threads(),
        torch.are_deterministic_algorithms_enabled(),
    )


def test_the_fit_contexts_restore_the_thread_state():
    before = _thread_state()
    with one_blas_thread(), fit_context():
        assert torch.get_num_threads() == 1
    assert _thread_state() == before


def test_the_refinement_search_is_repeatable_on_a_rank_deficient_jacobian() -> None:
    # two equal columns (collinear library terms); MINPACK's lm gave two answers here,
    # depending on what the freed arrays in between held
    rng = np.random.default_rng(0)
    a = rng.normal(size=(400, 6))
    a[:, 5] = a[:, 4]
    b = rng.normal(size=400)

    def resid(q):
        return a @ q + 0.1 * np.sin(q).sum() - b

    def jac(q):
        return a + 0.1 * np.cos(q)[None, :]

    junk_rng = np.random.default_rng(1)
    answers = set()
    for largest in (200_000, 2_000):  # what the freed memory holds decides lm's step
        for _ in range(40):
            junk = [
                np.full(int(junk_rng.integers(1, largest)), junk_rng.choice(FILLS))
                for _ in range(20)
            ]
            del junk
            answers.add(search(resid, jac, np.zeros(6), 20).x.tobytes())
    assert len(answers) == 1
