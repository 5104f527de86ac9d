"""Benchmarks run by `make bench`: each bench_*.py module has main() that prints its results."""
