"""The emulated link: delay and loss models, the in-order stream, the accelerated schedule, the
real-time hold queue, profile fitting, and delay compensation at the coupling point. Imports
nothing else of ``link``.
"""
