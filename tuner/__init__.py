"""tuner: automatic robust controller tuning for uncertain plants, with independent certificates."""

__version__ = "0.1.0"
