"""armesh: autoregressive mesh generation via next-level-of-detail prediction."""

__version__ = "0.1.0"
