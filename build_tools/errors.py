"""The exceptions of grindfmu's offline tools; the command line turns them into one-line messages."""


class GrindfmuError(Exception):
    """Base class of the errors the command line reports without a traceback."""


class BuildError(GrindfmuError):
    """An FMU could not be built or failed validation."""


class SimulationError(GrindfmuError):
    """A co-simulation failed: an FMU returned an error status or a bad value."""


class DataError(GrindfmuError, ValueError):
    """An input file (CSV, JSON) is missing, corrupt, or lacks a column."""


class IdentificationError(GrindfmuError):
    """A hysteresis model could not be fitted."""
