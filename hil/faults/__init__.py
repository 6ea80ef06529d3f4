"""Fault scenarios: the [[faults]] schedule of a scenario file (schedule), the injector that runs it inside a run
(injector) and the rogue node on the radio or CAN bus (rogue)."""
