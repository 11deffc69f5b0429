"""Studies on measured data: the shared methods under a benchmark's own protocol."""
