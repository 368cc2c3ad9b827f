"""octonav's REST API (FastAPI, versioned ``/v1``): :func:`app.api.main.create_app`."""
