# hierctl service: `hierctl serve` on port 8000, the SQLite history on the /data volume.
#   docker build -t hierctl .
#   docker run -p 8000:8000 -v hierctl-data:/data hierctl
# PostgreSQL instead of SQLite: -e HIERCTL_DATABASE_URL=postgresql+psycopg://... (psycopg, the
# `postgres` extra, is in the image). The same image runs a Dask cluster's scheduler and
# workers (`dask scheduler`, `dask worker`): compose.yaml puts it all together.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MPLBACKEND=Agg

WORKDIR /opt/hierctl
# pinned dependencies first: this layer is rebuilt only when a lock file changes. The runtime
# lock, plus the `postgres` extra (psycopg) at the versions requirements-dev.lock pins
COPY requirements.lock requirements-dev.lock ./
RUN pip install -r requirements.lock -c requirements-dev.lock "psycopg[binary]"
COPY pyproject.toml README.md ./
COPY app ./app
COPY sim ./sim
COPY planners ./planners
COPY controllers ./controllers
COPY migrations ./migrations
RUN pip install --no-deps . && rm -rf build *.egg-info
# The router's label loops compiled into the image (planners/native.py); the compiler is only
# needed for this layer, the library is found again by its key at run time
ENV HIERCTL_CACHE_DIR=/opt/hierctl/cache
RUN apt-get update && apt-get install -y --no-install-recommends gcc libc6-dev \
    && cd / && python -c "import planners.routing as r; assert str(r._ops.__file__).endswith('.so')" \
    && apt-get purge -y --auto-remove gcc libc6-dev && rm -rf /var/lib/apt/lists/*

RUN useradd --create-home --uid 10001 hierctl && mkdir /data && chown hierctl:hierctl /data
USER hierctl
ENV HIERCTL_DATA_DIR=/data
VOLUME ["/data"]
EXPOSE 8000

ENTRYPOINT ["hierctl", "serve"]
CMD ["--host", "0.0.0.0", "--port", "8000"]
