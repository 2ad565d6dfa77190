"""``vtol-bench``: how fast the two-process SITL runs, and how well the realtime loop keeps time.

Measures, on this machine, with the real processes started as ``vtol-sitl`` starts them (sim_bridge.sitl.launcher's
:class:`Instance`):

* **lockstep_speedup**: sim seconds per wall second of a full lockstep flight (autopilot + sim over UDP
  MAVLink, the autopilot's default GCS endpoints with telemetry at default rates, a socket of the bench bound
  on UDP 14550+10·i draining it, tlog on), ``--script 'arm@2,takeoff:10@3,land@40'``, 60 s of sim time at
  100 Hz; the median of ``--runs`` runs. Wall time counts from the first frame the sim serves to its end.
  The pair runs as ``vtol-sitl --speed 0`` runs one instance: with two or more cores, the sim and the autopilot
  on a core each, busy-waiting for each other (``--spin-us``); on one core, pinned together.
* **ceiling_speedup**: in the same runs, a bare two-process UDP ping-pong of the same two messages (the sensor
  frame SIM_STATE + SCALED_PRESSURE in one datagram, answered by HIL_ACTUATOR_CONTROLS), packed and parsed by
  pymavlink on both sides, pinned (and busy-waiting) as the pair is: steps per second ÷ 100.
  ``lockstep_over_ceiling`` is the ratio of the two medians. ``paired_over_ceiling`` is the median of each lockstep
  run over the ceiling run beside it (``_runs``, and a 95 % interval from six runs): a VM whose speed drifts during
  the bench (by 2× within minutes, seen on 2026-12-25) moves both runs of a pair alike.
  ``ceiling_fast_speedup``: the same ping-pong with the SITL's own framers (SimCodec / SimLink), its IPC floor.
* **one_core**: the same three figures with the pair pinned to one core and sleeping in poll() between
  datagrams (``vtol-sitl --no-spin``, and how every lockstep pair in the test suite runs).
  The pair goes to the least busy core (an instance number the launcher's rule pins there); the GCS sink reads
  in batches every 5 ms, off the pair's cores when there is a free one, so telemetry never has to wake it.
* **realtime**: 100 Hz and 400 Hz, ``--realtime`` for 20 s each: the autopilot's tick lateness p50 / p99 / max
  and missed ticks (its LoopStats, printed at exit), and the CPU % of one core of each process (the scheduler's
  run time from /proc/<pid>/schedstat over the measured window, after start-up).
* **realtime baseline**: beside each rate, an empty loop that sleeps to its deadlines the same way: the
  lateness and CPU the machine itself gives (a VM's timer wake-ups can be milliseconds late and cost CPU).
  ``p99_over_floor`` is the autopilot's p99 over the empty loop's. ``--realtime-runs N`` repeats each pair N times
  (the empty loop first on every other pass) and reports the median ratio and its 95 % interval (six pairs or
  more): a 20-s p99 on a VM moves by half from one run to the next.
* **stalls**: a loop that never sleeps reads the clock for a few seconds on each CPU; every gap over 1 ms is
  time the CPU was taken away (on a VM, by the hypervisor, whether or not the kernel counts it as steal).
  Lateness p99 cannot beat it.
* **core_step_us**: the median cost of one ``FlightCore.step`` (estimator, controller, reference, modes),
  measured in-process during a closed-loop take-off.

``--quick`` shortens everything (for the test), ``--json`` prints one JSON object, ``--runs N`` sets the number
of lockstep runs. A benchmark shares the machine: the load average is reported with the numbers.
"""
