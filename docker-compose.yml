# docker compose up: the world (hosting the Zenoh router), central and three robots, as in the README's
# first command (house, 3 robots, range 4 m, seed 1). The run ends by itself, with the world's exit code:
#   mkdir -p runs && RELAYMAP_UID=$(id -u) RELAYMAP_GID=$(id -g) docker compose up --build --exit-code-from world world
# Naming `world` starts its dependencies (credentials, central, robots) too but attaches to the world
# alone, so only its exit ends the run: the one-shot credentials service's exit, or a robot's, does not.
# Settings, each an environment variable with its default:
#   RELAYMAP_BASE (python:3.11-slim) the image to build from; RELAYMAP_UID, RELAYMAP_GID (1000) who the
#   processes run as, so that the results are the caller's; RELAYMAP_PORT (7447) the router's port;
#   RELAYMAP_SCENARIO (house; or a file under runs/, e.g. runs/my.yaml), RELAYMAP_RANGE (4),
#   RELAYMAP_SEED (1); RELAYMAP_RUNS (./runs) the host folder mounted as runs/. Results: runs/compose.
# Host networking keeps every frame on 127.0.0.1 and needs no Docker bridge; the build uses it too.
x-relaymap: &relaymap
  build:
    context: .
    network: host
    args:
      BASE: ${RELAYMAP_BASE:-python:3.11-slim}
  image: relaymap:latest
  network_mode: host
  user: "${RELAYMAP_UID:-1000}:${RELAYMAP_GID:-1000}"
  volumes:
    - ${RELAYMAP_RUNS:-./runs}:/app/runs

# Every process starts with this run's credentials; central and the robots start before the world and
# retry until its router is up.
x-after-credentials: &after-credentials
  credentials:
    condition: service_completed_successfully

services:
  credentials:
    <<: *relaymap
    # A fresh set for every run (runs/compose/credentials, 0600); each process gets only its own file.
    command: relaymap credentials --robots 3 --out runs/compose/credentials
  world:
    <<: *relaymap
    command: >-
      python -m world --scenario ${RELAYMAP_SCENARIO:-house} --robots 3 --range ${RELAYMAP_RANGE:-4}
      --seed ${RELAYMAP_SEED:-1} --listen tcp/127.0.0.1:${RELAYMAP_PORT:-7447} --out runs/compose
      --users runs/compose/credentials/users.txt --credentials runs/compose/credentials/world.cred
    depends_on:
      <<: *after-credentials
      central:
        condition: service_started
      robot1:
        condition: service_started
      robot2:
        condition: service_started
      robot3:
        condition: service_started
  central:
    <<: *relaymap
    command: >-
      python -m central --connect tcp/127.0.0.1:${RELAYMAP_PORT:-7447} --out runs/compose
      --credentials runs/compose/credentials/central.cred
    depends_on: *after-credentials
  robot1:
    <<: *relaymap
    command: >-
      python -m agents --id 1 --connect tcp/127.0.0.1:${RELAYMAP_PORT:-7447}
      --credentials runs/compose/credentials/robot1.cred
    depends_on: *after-credentials
  robot2:
    <<: *relaymap
    command: >-
      python -m agents --id 2 --connect tcp/127.0.0.1:${RELAYMAP_PORT:-7447}
      --credentials runs/compose/credentials/robot2.cred
    depends_on: *after-credentials
  robot3:
    <<: *relaymap
    command: >-
      python -m agents --id 3 --connect tcp/127.0.0.1:${RELAYMAP_PORT:-7447}
      --credentials runs/compose/credentials/robot3.cred
    depends_on: *after-credentials
