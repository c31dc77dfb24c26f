"""cycletime's service and command line (the REST API arrives with the service issue)."""
