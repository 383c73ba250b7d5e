"""facemodes: 3D facial expressions coded in the natural vibration modes of the actor's own neutral face."""

__version__ = "0.2.0"
