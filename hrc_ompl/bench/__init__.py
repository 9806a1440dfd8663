"""Benchmark suites behind ``hrc-ompl bench``; each module is one suite."""
