"""Station link layer: MAVLink 2 (signed) over a byte stream (mavutil) or over CAN FD (python-can)."""
