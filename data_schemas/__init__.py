"""Store formats of dogm-flow, one frozen subpackage per schema version. Stdlib and numpy only."""
