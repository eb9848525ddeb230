"""pycpm: the Consistent Particle Method for violent free-surface and water-air flows."""

from pycpm.operators.taylor import taylor_derivatives

__version__ = "0.1.0"

__all__ = ["taylor_derivatives", "__version__"]
