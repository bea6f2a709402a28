"""What an operator asks for (``RunRequest``), the test configurations, the options of a networked
run, and the ``RunPlan`` every part runs.
"""
