"""Benchmarks and tuning tools (commands that print their figures, not tests), with their scenario generators."""
