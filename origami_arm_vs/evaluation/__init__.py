"""Measuring the method: metrics, scenarios, baselines, plots and the benchmarks."""
