"""roughcharge.service: HTTP, storage and command-line adapters around ``core``."""
