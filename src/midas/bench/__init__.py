"""Throughput benchmarks behind `midas bench`."""
