"""The pure flight core: no clocks, no I/O, no globals. Time arrives as ``dt_s`` or timestamps."""
