"""Exceptions raised by bfr_gym. All derive from ``ValueError`` so callers can catch either."""


class BfrGymError(ValueError):
    """Base class of every error bfr_gym raises for bad input."""


class ConfigurationError(BfrGymError):
    """A configuration (tool, axes, bounds, path, gains) is invalid; the message lists what is accepted."""


class InputError(BfrGymError):
    """An array passed at run time has the wrong shape or non-finite entries."""
