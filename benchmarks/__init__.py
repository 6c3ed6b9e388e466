"""Benchmarks for sar-pz (run ``python benchmarks/throughput.py``)."""
