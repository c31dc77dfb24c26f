"""One router per resource: health, robots, jobs."""
