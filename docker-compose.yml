# Production-like stack: PostGIS and the octonav processing image.
#   docker compose up --build      # migrates, then processes the demo building into PostGIS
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

  # one-shot job: migrate, then run the whole chain on the bundled synthetic building into the database
  #   docker compose run --rm octonav octonav process /srv/octonav/in/scan.laz --out /srv/octonav/out/scan --db auto
  octonav:
    build: .
    command: ["sh", "-c", "python -m app.db.migrate && exec octonav demo --dir /srv/octonav/out/demo"]
    environment:
      DATABASE_URL: postgresql://octonav:octonav@db:5432/octonav
    volumes:
      - ./in:/srv/octonav/in:ro
      - outputs:/srv/octonav/out
    depends_on:
      db:
        condition: service_healthy

volumes:
  pgdata:
  outputs:
