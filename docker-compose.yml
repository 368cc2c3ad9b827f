# Production-like stack: PostGIS, the REST API behind a Caddy reverse proxy, queue workers, a one-shot demo.
#   docker compose up --build -d db api worker proxy  # API on http://localhost:8080/docs (through Caddy)
#   docker compose run --rm api octonav keys create --org brigade-north
#   docker compose up --scale worker=3 -d worker       # more workers (any machine that reaches db + data)
# Uploads and outputs live in the `data` volume, which every api and worker container mounts: workers on
# other machines need the same storage (NFS or similar) at OCTONAV_DATA_DIR.
x-octonav: &octonav
  build: .
  environment:
    DATABASE_URL: postgresql://octonav:octonav@db:5432/octonav
    OCTONAV_DATA_DIR: /srv/octonav/data
  volumes:
    - data:/srv/octonav/data
  depends_on:
    db:
      condition: service_healthy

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

  # migrates to head, then serves /v1 (OpenAPI at /docs)
  api:
    <<: *octonav
    command: ["sh", "-c", "python -m app.db.migrate && exec octonav serve --host 0.0.0.0 --port 8000"]
    # reached through `proxy` only; its own limits (OCTONAV_HEADER_TIMEOUT_S, OCTONAV_BODY_*) stay on too
    expose:
      - "8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://localhost:8000/readyz')"]
      interval: 5s
      timeout: 3s
      retries: 20

  # the only published port: header 10 s, body 10 min, idle 60 s, 2 GB bodies, credentials redacted in
  # its access log (deploy/Caddyfile)
  proxy:
    image: caddy:2.8
    ports:
      - "8080:80"
    volumes:
      - ./deploy/Caddyfile:/etc/caddy/Caddyfile:ro
    depends_on:
      api:
        condition: service_healthy

  # procrastinate workers: processing jobs plus the periodic batch tasks (stalled-job recovery, purge,
  # re-processing of flagged buildings)
  worker:
    <<: *octonav
    command: ["octonav", "worker", "--concurrency", "1"]
    depends_on:
      api:
        condition: service_healthy

  # one-shot job: the whole chain on the bundled synthetic building into the database
  #   docker compose run --rm demo
  demo:
    <<: *octonav
    profiles: ["demo"]
    command: ["sh", "-c", "python -m app.db.migrate && exec octonav demo --dir /srv/octonav/data/demo"]

volumes:
  pgdata:
  data:
