"""The operator console (Textual TUI). The App only composes panes; runs happen in a worker
thread through ``link.run.execute_run`` and reach the screen as throttled Messages."""
