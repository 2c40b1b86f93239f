"""Benchmark commands (``ccs-viz bench ...``)."""
