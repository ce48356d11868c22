"""Benchmarks: each file runs as a script (``python benchmarks/NAME.py``); the tests import
``benchmarks.gel_modulus.measure_modulus`` from the repository root (``python -m pytest``)."""
