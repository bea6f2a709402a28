"""The MiniHiL drivetrain test bench (paper Section 2.2.6, Table 7) over CAN.

``minihil.dbc`` + ``protocol`` (frames, counter, checksum), ``bus`` (python-can interfaces,
BLF/ASC logs), ``bench_physics`` + ``emulator`` + ``service`` (the software bench),
``scaling`` (vehicle in-wheel motor ↔ bench), ``client`` (``BenchDrivetrain``, the
``sim.coupling.Drivetrain`` over CAN) and ``launch`` (the embedded bench as processes).
"""
