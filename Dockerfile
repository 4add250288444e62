# One image for every relaymap process; docker-compose.yml picks the command.
FROM python:3.11-slim
WORKDIR /app
COPY . /app
RUN pip install --no-cache-dir .
