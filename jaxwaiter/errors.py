"""Exceptions raised for bad input. Every message names the field, the value and what is valid."""


class JaxwaiterError(Exception):
    """Base class of jaxwaiter's errors."""


class ModelError(JaxwaiterError, ValueError):
    """A robot description cannot be used (not a robot file, unknown link, unsupported joint)."""


class ScenarioError(JaxwaiterError, ValueError):
    """A scenario field has a wrong type, shape or value."""


class ClusterError(JaxwaiterError, RuntimeError):
    """A sweep cannot run on the cluster asked for (no Ray, no head at the address, workers lost)."""


def field_error(field: str, value: object, valid: str, cls: type = ScenarioError) -> Exception:
    """Build an error that names ``field``, its ``value`` and what would be ``valid``."""
    return cls(f"{field} = {value!r} is invalid: {valid}")
