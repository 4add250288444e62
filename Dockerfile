# One image for every relaymap process; docker-compose.yml picks each container's command.
# BASE names the Python 3.11 image to start from: the public python:3.11-slim by default, or a local
# stand-in where Docker Hub is out of reach (--build-arg BASE=local/python:3.11-slim).
ARG BASE=python:3.11-slim
FROM ${BASE}
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
# The dependencies first, read from pyproject.toml alone: this layer stays cached until pyproject.toml
# changes, so an edit to the code does not reinstall numpy, scipy, opencv or zenoh.
COPY pyproject.toml /app/
RUN python -c "import tomllib; p = tomllib.load(open('pyproject.toml', 'rb')); \
print('\n'.join(p['build-system']['requires'] + p['project']['dependencies']))" >/tmp/requirements.txt \
 && pip install -r /tmp/requirements.txt && rm /tmp/requirements.txt
COPY . /app
# Compiled here, since the containers run as the caller's uid, which cannot write into /app.
RUN pip install --no-deps --no-build-isolation . && python -m compileall -q /app
# Where the containers write: a home any uid can use; runs/ is the host folder mounted over /app/runs.
ENV HOME=/tmp
