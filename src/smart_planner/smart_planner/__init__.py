"""Path planner: Nav2-style inflation, optimal 8-connected A*, multi-robot space-time coordination."""
