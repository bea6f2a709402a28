"""FMI co-simulation FMUs in the loop: an edge beside ``sim`` (which stays pure), through FMPy.

``fmu.mapping`` reads the mapping file (TOML) that binds an FMU's variables to the coupling
signals, ``fmu.model`` reads and checks an FMU (its ``modelDescription.xml``, its binary, the
mapping against its variables and units), ``fmu.slave`` steps one instance at the exchange
period, and ``fmu.roles`` makes it the drivetrain, Module I or Module II.
"""
