"""Pydantic request and response models of the REST API (the only place they live)."""
