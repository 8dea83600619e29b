"""Benchmarks (not tests): measured speeds, reported by ``cpmctl bench --json``."""
