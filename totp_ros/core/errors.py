"""The one error type of the solver core: a path or limits that cannot be retimed."""


class RetimingError(ValueError):
    """Raised for bad input or an infeasible problem; the message names what and where."""


class ConfigurationError(RetimingError):
    """Raised for a limits or robot configuration that is wrong before any path is seen."""
