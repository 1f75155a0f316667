"""Benchmarks behind ``dogm bench``: functions that time a stage and return the numbers
(tests never time anything).

:mod:`.filter`: the filter's cycle time on a synthetic scene, against real time and the
memory-traffic floor. :mod:`.codecs`: size and speed of candidate chunk compressors.
"""
