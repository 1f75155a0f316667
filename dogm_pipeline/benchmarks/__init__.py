"""Benchmarks behind ``dogm bench``: functions that time a stage and return the numbers.

:mod:`.filter`: the filter's cycle time on a synthetic scene, against real time and the
memory-traffic floor.
"""
