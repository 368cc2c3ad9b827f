# octonav image; the database is the postgis service of docker-compose.yml.
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /srv/octonav

# dependencies first, so code edits do not reinstall them
COPY pyproject.toml README.md ./
COPY app/__init__.py app/__init__.py
RUN pip install -e '.[service]'

# an editable install keeps migrations/ (with each revision's SQL) beside the package, where app.db.migrate
# finds them
COPY alembic.ini ./
COPY migrations migrations
COPY app app

RUN useradd --system --home-dir /srv/octonav octonav && mkdir -p out data .numba && chown octonav out data .numba
# the routing kernels' machine code (numba): compiled by the first process, reused by the others
ENV OCTONAV_DATA_DIR=/srv/octonav/data NUMBA_CACHE_DIR=/srv/octonav/.numba
USER octonav
CMD ["octonav", "--help"]
