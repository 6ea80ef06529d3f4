"""Live views of a run: Foxglove channels (station.viz.channels, scene, station_view), their sinks (an MCAP file
and the Foxglove WebSocket server: station.viz.sinks), and the operator console (station.viz.console, operator).
"""
