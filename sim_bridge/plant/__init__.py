"""The simulated vehicle: vertical dynamics (``dynamics``), the barometer (``baro``) and the sensor-fault and
disturbance schedule on sim time (``faults``). Pure models: no sockets, no clocks, randomness only injected."""
