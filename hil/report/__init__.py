"""What a finished run reports: the figures (metrics), report.json and the terminal summary (summary) and the
trajectory picture (plot)."""
