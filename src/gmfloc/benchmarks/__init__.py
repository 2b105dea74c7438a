"""Benchmark studies built on :mod:`gmfloc.montecarlo`.

- :mod:`gmfloc.benchmarks.tricyclist` — Psiaki's blind tricyclist (SPEC §2).
"""
