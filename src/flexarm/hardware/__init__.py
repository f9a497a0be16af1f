"""Running a controller on an arm in real time: the runner, the I/O adapters, the
virtual arm that stands in for the hardware (docs/hardware.md)."""
