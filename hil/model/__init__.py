"""The simulated physical world: differential-drive robots, the target, obstacles, contacts (world) and the sensors
sampled from it (sensors). Pure simulation on simulated time: no I/O, no processes, no clocks."""
