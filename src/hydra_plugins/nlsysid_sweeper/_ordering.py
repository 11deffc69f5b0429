"""Longest jobs first: a sweep's jobs sorted by the rank of their override values."""

from collections.abc import Sequence


def _split(override: str) -> tuple[str, str]:
    key, _, value = override.partition("=")
    return key.lstrip("+~"), value


def order_jobs(
    jobs: Sequence[Sequence[str]], order: dict[str, Sequence[str]] | None
) -> list[list[str]]:
    """``jobs`` sorted (stably) by the rank of their values in ``order``."""
    if not order:
        return [list(j) for j in jobs]
    ranks = {k: {str(v): i for i, v in enumerate(vals)} for k, vals in order.items()}

    def key(job: Sequence[str]) -> tuple[int, ...]:
        values = dict(_split(o) for o in job)
        return tuple(
            r.get(values.get(k, ""), len(r)) if k in values else len(r)
            for k, r in ranks.items()
        )

    return [list(j) for j in sorted(jobs, key=key)]
