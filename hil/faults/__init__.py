"""Fault scenarios: the [[faults]] schedule of a scenario file (schedule), the injector that runs it inside a run
(injector), the rogue node on the radio or CAN bus (rogue) and the attackers on the positioning feed and on the
framing (spoofer: fake target fixes, fake headers)."""
