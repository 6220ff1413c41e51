"""Benchmarks and scenario generators of the pure core (commands, not tests)."""
