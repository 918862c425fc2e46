"""pinilc: adaptive iterative learning control of a screw-driven three-joint arm."""

__version__ = "0.1.0"
