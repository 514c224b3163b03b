# syntax=docker/dockerfile:1
# roughcharge REST service image. Build:  docker build -t roughcharge .
# Run:   docker run -e ROUGHCHARGE_API_KEY=... -p 8000:8000 -v rc-store:/var/lib/roughcharge roughcharge
# The same image runs the Dask scheduler and workers of compose.yaml (`dask scheduler`,
# `dask worker tcp://scheduler:8786`), so workers have the exact roughcharge of the service.
ARG PYTHON_IMAGE=python:3.11-slim-bookworm

# ---------------------------------------------------------------------------------------------
# builder: the project's dependencies (wheels) into a venv first, then the project itself.
# ---------------------------------------------------------------------------------------------
FROM ${PYTHON_IMAGE} AS builder
ARG EXTRAS=distributed,fast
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
# The numba kernels (extra `fast`, core/kernels.py) compiled once here, by a tiny build, into
# the cache the runtime stage copies to NUMBA_CACHE_DIR: the first table build of a new container
# loads them instead of compiling them (about 6 CPU-s). numba keys the cache by the kernels'
# source (path, mtime: the same files in both stages) and the CPU: on another CPU it compiles
# into that writable directory once. Without numba (EXTRAS without `fast`) the cache stays empty.
ENV NUMBA_CACHE_DIR=/opt/numba-cache
RUN mkdir -p "$NUMBA_CACHE_DIR" \
    && if python -c "import numba" 2>/dev/null; then ROUGHCHARGE_KERNELS=numba python -c "from roughcharge.core import kernels; from roughcharge.service.pipeline.builder import build_table; build_table({'particle': {'material': 'PE'}, 'wall': {'material': 'stainless-steel'}, 'roughness': {'preset': 'pe-nascent'}, 'model': 'persson', 'velocity_m_s': {'min': 0.1, 'max': 2.0, 'n': 2}, 'radius_m': {'min': 3e-4, 'max': 6e-4, 'n': 2}, 'surfaces': 4, 'seed': 1, 'charging': {'reference': {'velocity_m_s': 0.91, 'radius_m': 4.5e-4, 'saturation_charge_C': -1e-11}}}, workers=1); assert kernels.backend() == 'numba'"; fi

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
# numba's cache on the data volume, owned by the service's user: it survives restarts, a new
# named volume starts with the pre-compiled kernels (Docker copies the image's files into it),
# and where the directory is not writable (a root-owned bind mount) the numpy kernels run, with
# the same results (core/kernels.py).
COPY --from=builder --chown=10001:10001 /opt/numba-cache /var/lib/roughcharge/numba-cache
# Settings are environment variables (service/api/settings.py); ROUGHCHARGE_API_KEY must be given
# at run time (docker run -e / compose env_file): the service refuses to start without it.
# Connection limits: a request head must arrive within HEADER_TIMEOUT_S of the connection (or
# request) start, a stalled body is a 408 after BODY_TIMEOUT_S, idle keep-alive connections close
# after KEEP_ALIVE_S, and beyond LIMIT_CONCURRENCY connections uvicorn answers 503; raise the
# container's open-file limit above it (compose: ulimits.nofile).
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    ROUGHCHARGE_HOST=0.0.0.0 \
    ROUGHCHARGE_PORT=8000 \
    ROUGHCHARGE_STORE=/var/lib/roughcharge/store \
    NUMBA_CACHE_DIR=/var/lib/roughcharge/numba-cache \
    ROUGHCHARGE_LOG_LEVEL=info \
    ROUGHCHARGE_HEADER_TIMEOUT_S=10 \
    ROUGHCHARGE_BODY_TIMEOUT_S=60 \
    ROUGHCHARGE_KEEP_ALIVE_S=5 \
    ROUGHCHARGE_LIMIT_CONCURRENCY=4096
VOLUME ["/var/lib/roughcharge"]
WORKDIR /var/lib/roughcharge
USER 10001:10001
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import os, sys, urllib.request; r = urllib.request.urlopen('http://127.0.0.1:%s/health' % os.environ.get('ROUGHCHARGE_PORT', '8000'), timeout=4); sys.exit(0 if r.status == 200 else 1)"]
# Binds ROUGHCHARGE_HOST (0.0.0.0) : ROUGHCHARGE_PORT; exits 2 at once if ROUGHCHARGE_API_KEY is unset.
CMD ["roughcharge", "serve", "--api-key-env", "ROUGHCHARGE_API_KEY"]
