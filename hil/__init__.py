"""clusterspace hardware-in-the-loop harness: world physics, sensors, radio, CAN bus, scenarios."""
