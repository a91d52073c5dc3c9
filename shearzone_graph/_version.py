"""The package version, in one place (read by the build and by every record the package writes)."""

__version__ = "0.1.0"
