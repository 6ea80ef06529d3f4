"""clusterspace central station: cluster space kinematics, control, missions, tracking and the runtime loop."""
