"""Benchmarks for sar-pz (run ``python -m sar_pz.bench.throughput``)."""
