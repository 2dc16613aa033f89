"""The package's exceptions.

Every error raised on purpose by softtripod derives from :class:`SofttripodError` and from the
built-in exception a caller would expect (``ValueError`` for bad values, ``TimeoutError`` for
hardware that does not answer, ...), so ``except ValueError`` keeps working.
"""

__all__ = [
    "SofttripodError",
    "ShapeError",
    "NonFiniteError",
    "ConfigError",
    "ParameterError",
    "ParameterTypeError",
    "DataFileError",
    "OutputError",
    "ResourceLimitError",
    "SingularMatrixError",
    "UnstableGainsError",
    "NotResetError",
    "ServoLimitError",
    "ProtocolError",
    "HardwareTimeout",
    "PortInUseError",
    "SimulationDiverged",
    "MissingDependencyError",
]


class SofttripodError(Exception):
    """Base class of every error raised by softtripod."""


class ShapeError(SofttripodError, ValueError):
    """An array has the wrong shape."""


class NonFiniteError(SofttripodError, ValueError):
    """An array holds NaN or infinite entries where finite numbers are required."""


class ConfigError(SofttripodError, ValueError):
    """A scenario or configuration file (or dict) is malformed; the message names the key."""


class ParameterError(SofttripodError, ValueError):
    """A function argument or a parameter has a value outside its domain; the message names it."""


class ParameterTypeError(SofttripodError, TypeError):
    """A function argument or a parameter has the wrong type; the message names it."""


class DataFileError(SofttripodError, ValueError):
    """A CSV or log file cannot be read; the message names the file and line."""


class OutputError(SofttripodError, OSError):
    """An output file or directory cannot be written; the message names the path and the reason."""


class ResourceLimitError(SofttripodError, ValueError):
    """A run would need more memory or time steps than the stated limit (see the message)."""


class SingularMatrixError(SofttripodError, ValueError):
    """A matrix that must be invertible (the input matrix B) is singular or badly conditioned."""


class UnstableGainsError(SofttripodError, ValueError):
    """Controller or observer gains do not give stable error dynamics."""


class NotResetError(SofttripodError, RuntimeError):
    """``step()`` was called on a streaming object before ``reset()``."""


class ServoLimitError(SofttripodError, ValueError):
    """A servo command lies outside the configured range and clamping was not allowed."""


class ProtocolError(SofttripodError, ValueError):
    """A frame or packet does not follow its protocol."""


class HardwareTimeout(SofttripodError, TimeoutError):
    """A device or stream did not answer within its deadline."""


class PortInUseError(SofttripodError, OSError):
    """A local port an emulator must bind is taken by another program.

    Parameters
    ----------
    message : str
        What is in use, for the user.
    port : int
        The port number.
    role : str
        Which endpoint: "command" or "data" (NatNet, UDP) or "serial" (the servo board's TCP port).
    """

    def __init__(self, message: str, port: int, role: str):
        super().__init__(message)
        self.port = port
        self.role = role


class SimulationDiverged(SofttripodError, ArithmeticError):
    """A numerical integration produced non-finite values or failed to converge."""


class MissingDependencyError(SofttripodError, ImportError):
    """An optional dependency (an extra such as ``softtripod[gym]``) is not installed."""
