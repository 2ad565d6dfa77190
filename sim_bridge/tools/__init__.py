"""Tools around the SITL: ``bench`` (``vtol-bench``, split by measurement) and ``fault_proxy`` (a UDP proxy that
drops, duplicates, reorders, delays and corrupts datagrams, for tests)."""
