"""Rerun recordings of runs: blueprint (what is shown), streams (how samples go out),
the recorder (a run as it goes), export (a stored run), and the names, space and checks
they share."""
