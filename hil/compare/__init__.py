"""Side-by-side speed against the simulators users would pick instead (``make bench-compare``)."""
