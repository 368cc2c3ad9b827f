# Production-like stack: PostGIS, the REST API and the processing worker.
#   docker compose up --build      # API on http://localhost:8000
services:
  db:
    image: postgis/postgis:15-3.4
    environment:
      POSTGRES_USER: octonav
      POSTGRES_PASSWORD: octonav
      POSTGRES_DB: octonav
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U octonav -d octonav"]
      interval: 2s
      timeout: 3s
      retries: 30

  api:
    build: .
    # migrations at start-up (an advisory lock makes concurrent start-ups migrate once), then serve
    command: ["sh", "-c", "python -m app.db.migrate && exec uvicorn app.api.main:app --host 0.0.0.0 --port 8000"]
    environment:
      DATABASE_URL: postgresql://octonav:octonav@db:5432/octonav
    ports:
      - "8000:8000"
    volumes:
      - uploads:/srv/octonav/out
    depends_on:
      db:
        condition: service_healthy

  worker:
    build: .
    command: ["sh", "-c", "python -m app.db.migrate && exec octonav worker"]
    environment:
      DATABASE_URL: postgresql://octonav:octonav@db:5432/octonav
    volumes:
      - uploads:/srv/octonav/out
    depends_on:
      db:
        condition: service_healthy

volumes:
  pgdata:
  uploads:
