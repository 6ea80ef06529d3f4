"""What carries bytes between the nodes: the radio-modem channel (radio), the CAN FD bus (canbus: the simulated-time
model, the user-space bus server and the python-can interface), the robots' lockstep links (lockstep) and the
in-process station's end of the radio or bus (station_link)."""
