# One image for the API and the workers (docker-compose.yml picks the command).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    NACRELAB_DATA_DIR=/data

WORKDIR /app
# The server extra (API + workers + engine: `nacrelab[server]`) at exactly its locked versions, each
# checked against its hash (requirements.lock, `make lock`), then the project itself with the locked
# setuptools and no resolution of its own (--no-deps): nothing unpinned is downloaded.
COPY requirements.lock ./
RUN pip install --require-hashes -r requirements.lock
COPY pyproject.toml README.md* ./
COPY contract ./contract
COPY engine ./engine
COPY worker ./worker
COPY backend ./backend
COPY nacrelab ./nacrelab
COPY frontend ./frontend
RUN pip install --no-deps --no-build-isolation . && useradd --create-home --uid 1000 nacrelab && mkdir -p /data && chown nacrelab /data

USER nacrelab
VOLUME ["/data"]
EXPOSE 8000
CMD ["uvicorn", "backend.main:app", "--host", "0.0.0.0", "--port", "8000"]
