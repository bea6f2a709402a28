"""The MiniHiL drivetrain test bench (paper Section 2.2.6, Table 7) over CAN.

``minihil.dbc`` + ``protocol`` (frames, counter, checksum, fault bits), ``bus`` (python-can
interfaces, BLF/ASC logs), ``bench_physics`` + ``emulator`` + ``service`` (the software bench),
``scaling`` (vehicle in-wheel motor ↔ bench), ``load_law`` (the two motors' torque setpoints),
``can_side`` + ``bench_link`` + ``lockstep_link`` (the client's CAN side: what both links
share; sender and receiver threads in real time; one frame and its answer per exchange in lock
step), ``telemetry`` (frame rates, counters, faults seen: the ``bench`` health in
``run.json``), ``client`` (``BenchDrivetrain``, the ``sim.coupling.Drivetrain`` over CAN) and
``bench_columns`` (its ``signals.parquet`` columns), ``launch`` (the embedded bench: processes
in real time, in this process in virtual time) and ``session`` (what a node holds for a bench
run).
"""
