"""Errors a user can act on. The CLI prints their message on one line and exits non-zero."""


class UniactError(Exception):
    """Base class for every error caused by user input (files, arguments, data)."""


class ConfigError(UniactError):
    """A configuration file or argument holds a value that is not allowed.

    The message names the file, the field, the bad value and what is allowed.
    """

    def __init__(self, source: str, field: str, message: str):
        self.source = source
        self.field = field
        super().__init__(f"{source}: {field}: {message}" if field else f"{source}: {message}")


class NonFiniteActionError(UniactError):
    """An action, or the joint target or gripper opening it asks for, holds NaN or infinity.

    Raised by `InterfaceExecutor(strict=True)` (a real-robot loop can catch it and stop); the
    default executor holds the last safe command instead and reports `JointCommand.refused`.
    """


class NonFiniteObservationError(UniactError):
    """A policy input (proprio or a camera image) holds NaN or infinity: the policy refuses it."""
