"""The package version (one place; ``jaxwaiter.__version__``)."""

__version__ = "0.1.0"
