"""Benchmarks that print numbers (``dogm bench ...``); tests never time anything."""
