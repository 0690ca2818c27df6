"""Benchmarks derived from R2R: Room-for-Room (R4R) and R2R-Last (``syfis derive``, docs/data.md)."""
