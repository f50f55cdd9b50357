"""Benchmarks: the speed/accuracy trade, the stability map, and raw speed."""
