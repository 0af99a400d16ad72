"""HIL test bench and telemetry service for a two-link brachiating power-line robot."""

__version__ = "0.1.0"
