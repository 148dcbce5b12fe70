"""sos-bench: the reference benchmark for perceptive inspection (paper: "Sight Over Site")."""

__version__ = "0.1.0"
