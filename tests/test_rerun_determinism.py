"""Reruns reproduce: a job's numbers do not depend on what ran before it in the process.

Hydra's joblib launcher reuses each worker process for many jobs, and which jobs a worker
gets depends on timing; so a job must leave no state behind (thread counts, thread limits,
torch flags) that changes the next one's arithmetic.
"""

from __future__ import annotations

import threadpoolctl
import torch

from nlsysid.blas_threads import one_blas_thread
from nlsysid.identify.n3arx.torch_setup import fit_context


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
