"""wadc: wide-area damping control toolchain."""

__version__ = "0.1.0"
