# docker compose up: the world (hosting the Zenoh router), central and three robots.
# Host networking keeps every frame on loopback; the Docker bridge is not used.
# The credentials service makes this run's users first (runs/compose/credentials, 0600); each process
# then gets only its own file, and the router admits no one else.
x-relaymap: &relaymap
  build: .
  image: relaymap:latest
  network_mode: host
  volumes:
    - ./runs:/app/runs

x-after-credentials: &after-credentials
  credentials:
    condition: service_completed_successfully

services:
  credentials:
    <<: *relaymap
    command: python -m relaymap.cli credentials --robots 3 --out runs/compose/credentials
  world:
    <<: *relaymap
    command: >-
      python -m world --scenario house --robots 3 --range 4 --seed 1 --listen tcp/127.0.0.1:7447 --out runs/compose
      --users runs/compose/credentials/users.txt --credentials runs/compose/credentials/world.cred
    depends_on: *after-credentials
  central:
    <<: *relaymap
    command: >-
      python -m central --connect tcp/127.0.0.1:7447 --out runs/compose
      --credentials runs/compose/credentials/central.cred
    depends_on: *after-credentials
  robot1:
    <<: *relaymap
    command: python -m agents --id 1 --connect tcp/127.0.0.1:7447 --credentials runs/compose/credentials/robot1.cred
    depends_on: *after-credentials
  robot2:
    <<: *relaymap
    command: python -m agents --id 2 --connect tcp/127.0.0.1:7447 --credentials runs/compose/credentials/robot2.cred
    depends_on: *after-credentials
  robot3:
    <<: *relaymap
    command: python -m agents --id 3 --connect tcp/127.0.0.1:7447 --credentials runs/compose/credentials/robot3.cred
    depends_on: *after-credentials
