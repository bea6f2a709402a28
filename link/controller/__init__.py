"""The run controller of a networked configuration: the local node processes it starts, its view of
the nodes, START/STOP/ABORT.
"""
