# Track nothing (tests, quick looks); the job still returns its metrics.
_target_: nlsysid.tracking.NullTracker
