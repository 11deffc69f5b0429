"""The torch set-up of an N3ARX fit: the version it needs, one thread, deterministic
algorithms, and the seeds of its ``torch.Generator`` objects.

Randomness comes only from ``random_state`` through generators seeded here; torch's global
generator is never touched. During a fit torch runs on one thread with deterministic
algorithms (both restored afterwards), so the same seed gives the same weights bit for bit
on a CPU.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch

#: the oldest torch N3ARX runs on: its Adam step calls the fused Adam kernel, which has a
#: CPU implementation from torch 2.4 on (pytorch#123074)
TORCH_MIN = (2, 4)


def check_torch_version(version: str) -> None:
    """Raise ImportError, naming the requirement, if ``version`` is older than
    :data:`TORCH_MIN` (checked before any fit starts: the failure would otherwise be a
    missing-kernel error in the first Adam step)."""
    match = re.match(r"(\d+)\.(\d+)", version)
    if match is None or (int(match[1]), int(match[2])) < TORCH_MIN:
        raise ImportError(
            f"N3ARX needs torch >= {TORCH_MIN[0]}.{TORCH_MIN[1]} (fused Adam on the CPU), "
            f"found {version}: pip install 'torch>=2.4,<2.14'"
        )


@contextmanager
def fit_context() -> Iterator[None]:
    """One thread and deterministic algorithms for the duration of a fit (restored after)."""
    check_torch_version(torch.__version__)
    n_threads = torch.get_num_threads()
    det = torch.are_deterministic_algorithms_enabled()
    warn_only = torch.is_deterministic_algorithms_warn_only_enabled()
    # torch.use_deterministic_algorithms also sets torch._inductor's flag, and importing
    # torch._inductor (and torch._dynamo) is slow, once per process. Nothing here is
    # compiled, so set the eager flag alone where torch exposes it.
    set_det = getattr(torch._C, "_set_deterministic_algorithms", None)
    if set_det is None:  # pragma: no cover - every torch in the pinned range has it
        set_det = torch.use_deterministic_algorithms
    torch.set_num_threads(1)
    set_det(True, warn_only=False)
    try:
        yield
    finally:
        set_det(det, warn_only=warn_only)
        torch.set_num_threads(n_threads)


def seed_sequence(random_state: Any) -> np.random.SeedSequence:
    """``random_state`` (None, a seed, a Generator or a SeedSequence) as a SeedSequence."""
    if isinstance(random_state, np.random.SeedSequence):
        return random_state
    if isinstance(random_state, np.random.Generator):
        return np.random.SeedSequence(int(random_state.integers(2**63)))
    if random_state is None:
        return np.random.SeedSequence()
    return np.random.SeedSequence(int(random_state))


def torch_seed(ss: np.random.SeedSequence) -> int:
    """A ``torch.Generator`` seed drawn from ``ss``."""
    return int(ss.generate_state(1, np.uint64)[0] & np.uint64(2**63 - 1))
