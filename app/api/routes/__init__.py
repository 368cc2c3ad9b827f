"""One router module per resource (FastAPI template layout)."""
