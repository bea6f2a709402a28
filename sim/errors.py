"""The one exception tree of xilbench.

It lives in ``sim`` because every other package may import ``sim``; it imports nothing.
The CLI turns any ``XilbenchError`` into a one-line message and a non-zero exit status;
the TUI turns it into a notification.
"""


class XilbenchError(Exception):
    """Root of all errors that xilbench reports to the operator."""


class ConfigError(XilbenchError):
    """A configuration, preset, cycle or option is invalid (names the file and key)."""


class LinkError(XilbenchError):
    """The distributed link failed: peer unreachable, peer lost, protocol violation."""


class BenchError(XilbenchError):
    """The test bench (CAN) failed or reported a fault."""


class RunStoreError(XilbenchError):
    """A run folder is missing, corrupt, or cannot be written."""


class AnalysisError(XilbenchError):
    """A comparison is meaningless or its inputs are invalid."""


class RunAbortedError(XilbenchError):
    """A run stopped before its end; the data recorded so far was kept in ``run_dir``."""

    def __init__(self, message: str, run_dir: object = None) -> None:
        super().__init__(message)
        self.run_dir = run_dir


class FmuError(XilbenchError):
    """An FMU cannot be used or failed in a call (names the FMU and the call)."""
