"""airobots: the AIRobots aerial service robot simulator, ground station, recorder and replay."""

__version__ = "0.1.0"
PROTOCOL_VERSION = "1.0"

__all__ = ["PROTOCOL_VERSION", "__version__"]
