# syntax=docker/dockerfile:1
# roughcharge REST service image (issue 8). Build:  docker build -t roughcharge .
# Run:   docker run -e ROUGHCHARGE_API_KEY=... -p 8000:8000 -v rc-store:/var/lib/roughcharge roughcharge
# The same image runs the Dask scheduler and workers of compose.yaml (`dask scheduler`,
# `dask worker tcp://scheduler:8786`), so workers have the exact roughcharge of the service.
ARG PYTHON_IMAGE=python:3.11-slim-bookworm

# ---------------------------------------------------------------------------------------------
# builder: the project's dependencies (wheels) into a venv first, then the project itself.
# ---------------------------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS builder
ARG EXTRAS=distributed
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
WORKDIR /src
# Only the dependency list: this layer (the slow one) is rebuilt only when pyproject changes.
# The wheels' own test suites (scipy's and numpy's `tests` folders, about 50 MB) are removed
# in the same layer; pip and setuptools leave the venv after the project is installed (26 MB):
# the runtime image installs nothing.
COPY pyproject.toml ./
RUN python -c "import os, tomllib; p = tomllib.load(open('pyproject.toml', 'rb'))['project']; extras = [e for e in os.environ.get('EXTRAS', '').split(',') if e]; reqs = p['dependencies'] + [r for e in extras for r in p['optional-dependencies'][e]]; open('requirements.txt', 'w').write('\n'.join(reqs) + '\n')" \
    && pip install --only-binary=:all: -r requirements.txt \
    && find /opt/venv/lib -depth -type d -name tests -path '*/site-packages/*' -exec rm -rf {} +
# The source, installed without touching the dependencies.
COPY README.md ./
COPY core ./core
COPY service ./service
COPY clients ./clients
RUN pip install --no-deps . \
    && pip uninstall --yes --quiet pip setuptools

# ---------------------------------------------------------------------------------------------
# runtime: slim base, the venv only, non-root.
# ---------------------------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS runtime
LABEL org.opencontainers.image.title="roughcharge" \
      org.opencontainers.image.description="Triboelectric charge lookup tables for CFD-DEM codes (REST service)" \
      org.opencontainers.image.licenses="MIT"
RUN groupadd --system --gid 10001 roughcharge \
    && useradd --system --uid 10001 --gid roughcharge --home-dir /var/lib/roughcharge \
       --no-create-home --shell /usr/sbin/nologin roughcharge \
    && mkdir -p /var/lib/roughcharge/store \
    && chown -R roughcharge:roughcharge /var/lib/roughcharge
COPY --from=builder /opt/venv /opt/venv
# Settings are environment variables (service/api/settings.py); ROUGHCHARGE_API_KEY must be given
# at run time (docker run -e / compose env_file): the service refuses to start without it.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    ROUGHCHARGE_HOST=0.0.0.0 \
    ROUGHCHARGE_PORT=8000 \
    ROUGHCHARGE_STORE=/var/lib/roughcharge/store \
    ROUGHCHARGE_LOG_LEVEL=info
VOLUME ["/var/lib/roughcharge"]
WORKDIR /var/lib/roughcharge
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, sys, urllib.request; r = urllib.request.urlopen('http://127.0.0.1:%s/health' % os.environ.get('ROUGHCHARGE_PORT', '8000'), timeout=4); sys.exit(0 if r.status == 200 else 1)"]
# Binds ROUGHCHARGE_HOST (0.0.0.0) : ROUGHCHARGE_PORT; exits 2 at once if ROUGHCHARGE_API_KEY is unset.
CMD ["roughcharge", "serve", "--api-key-env", "ROUGHCHARGE_API_KEY"]
