# fleetd with its database on a volume, and simulated robots for the paper's world.
services:
  fleetd:
    build: {context: .., dockerfile: docker/Dockerfile}
    ports: ["127.0.0.1:8080:8080"]
    volumes: [fleetd-data:/var/lib/fleetd]
    environment: {FLEETD_LOG_FORMAT: json}
  fleetsim:
    build: {context: .., dockerfile: docker/Dockerfile}
    entrypoint: ["fleetsim", "--server", "http://fleetd:8080", "--speedup", "20"]
    depends_on: [fleetd]
volumes:
  fleetd-data: {}
