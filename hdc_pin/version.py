"""The package version (also ``hdc_pin.__version__``; keep it equal to pyproject.toml's)."""

__version__ = "0.1.0"
