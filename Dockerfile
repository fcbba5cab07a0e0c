# Treasure Hunt Lab. Build: docker build -t treasurehunt .
# Run:   docker run --rm -p 8000:8000 -v treasurehunt-data:/data treasurehunt
# The web app listens on 0.0.0.0:8000 inside; each watch run's viser server stays on the container's
# loopback and is reached only through the app's relay. The experimenter token is printed at the first
# start (docker logs), or set it with -e TREASUREHUNT_ADMIN_TOKEN=...; PostgreSQL instead of SQLite:
# -e TREASUREHUNT_DATABASE_URL=postgresql+psycopg://user:pass@host/db
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    # numba caches compiled kernels beside the installed package; keep them in a writable place instead.
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    # the pages are not part of the installed package: they are served from here
    TREASUREHUNT_STATIC_DIR=/srv/treasurehunt/static

WORKDIR /srv/treasurehunt
COPY pyproject.toml README.md ./
COPY sim ./sim
COPY strategies ./strategies
COPY app ./app
COPY static ./static
RUN pip install . && useradd --create-home treasurehunt && mkdir -p /data && chown treasurehunt /data
USER treasurehunt
VOLUME /data

EXPOSE 8000
CMD ["treasurehunt", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
