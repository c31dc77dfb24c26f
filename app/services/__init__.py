"""What the routes do besides HTTP: conversions, service limits, work offloaded to helpers."""
