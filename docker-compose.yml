# docker compose up: the world (hosting the Zenoh router), central and three robots.
# Host networking keeps every frame on loopback; the Docker bridge is not used.
x-relaymap: &relaymap
  build: .
  image: relaymap:latest
  network_mode: host
  volumes:
    - ./runs:/app/runs

services:
  world:
    <<: *relaymap
    command: python -m world --scenario house --robots 3 --range 4 --seed 1 --listen tcp/127.0.0.1:7447 --out runs/compose
  central:
    <<: *relaymap
    command: python -m central --connect tcp/127.0.0.1:7447 --out runs/compose
    depends_on: [world]
  robot1:
    <<: *relaymap
    command: python -m agents --id 1 --connect tcp/127.0.0.1:7447
    depends_on: [world]
  robot2:
    <<: *relaymap
    command: python -m agents --id 2 --connect tcp/127.0.0.1:7447
    depends_on: [world]
  robot3:
    <<: *relaymap
    command: python -m agents --id 3 --connect tcp/127.0.0.1:7447
    depends_on: [world]
