"""uav-spline-env: adaptive B-spline UAV path smoothing as a library and Gymnasium environments."""

__version__ = "0.1.0"
