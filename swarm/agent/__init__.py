"""The agent process: spawn, plan, drive; it never imports the world package or pymunk."""
