"""The package version, in a leaf module: pyproject.toml reads it (setuptools' dynamic version) and so does every
output file's metadata."""

__version__ = "0.1.0"
