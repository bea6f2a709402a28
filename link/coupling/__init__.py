"""The module behind a node, model or bench: the ``Stepper`` protocol, the coupling signals, Module
I and Module II steppers, the toy models.
"""
