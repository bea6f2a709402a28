"""A node: one module in its own process (``python -m link.node``), its inbox, channel, control
state, loops and tables. Never imports the controller.
"""
