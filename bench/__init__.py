"""Benchmarks and peer comparisons; each runs from the repository root as
``python -m bench.<name>`` and writes its section of ``bench/RESULTS.md``."""
