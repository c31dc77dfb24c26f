"""Service configuration, logging and the service's own errors.

May import: the planner only (a test enforces it).
"""
