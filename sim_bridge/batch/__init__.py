"""Batch experiments in one process on the sim clock: ``closed_loop`` (plant + barometer + the flight core,
no sockets), ``metrics`` (step-response figures), ``paper`` (``vtol-paper``, the paper's experiments)."""
