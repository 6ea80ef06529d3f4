"""The simulated physical world: differential-drive robots, obstacles, contacts and the safety monitor (world), the
target robot's motions (targets) and the sensors sampled from the world (sensors). Pure simulation on simulated
time: no I/O, no processes, no clocks."""
