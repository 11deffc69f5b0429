"""Reruns reproduce: a job's numbers do not depend on what ran before it in the process.

Hydra's joblib launcher reuses each worker process for many jobs, and which jobs a worker
gets depends on timing; so a job must leave no state behind (thread counts, thread limits,
torch flags) that changes the next one's arithmetic.
"""

from __future__ import annotations

import pytest
import threadpoolctl
import torch

from nlsysid.blas_threads import one_blas_thread
from nlsysid.config import compose
from nlsysid.experiment import run_one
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


def _job(method: str) -> float:
    cfg = compose(
        [
            "quick=true",
            "tracking=none",
            "experiment=noise",
            "plant=cstr",
            f"method={method}",
            "noise=snr30",
            "canm=none",
        ]
    )
    return run_one(cfg)["test/rmse"]


@pytest.mark.slow
def test_a_noisy_sindyc_job_gives_the_same_rmse_after_other_jobs():
    # the noise ablation's SINDYc fit on the CSTR is the pipeline's most sensitive cell
    # (its refinement's Jacobian is rank-deficient: a binary input makes 1, qc and qc^2
    # collinear), so a changed last bit anywhere upstream shows in its test RMSE
    before = _thread_state()
    alone = _job("sindyc")
    for other in ("n3arx", "ksindyc", "nl2sq"):
        _job(other)
        assert _job("sindyc") == alone, f"after {other}"
    assert _thread_state() == before
