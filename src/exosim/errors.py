"""Errors that the CLI turns into one clear line and exit code 2."""


class ExosimError(Exception):
    """Bad input from a user: a model, a config, an option. The message names the problem."""


class ModelError(ExosimError):
    """A model file that exosim cannot simulate (missing, unparsable, or outside the supported class)."""


class ConfigError(ExosimError):
    """A bad parameter, option or config key."""
