# One server shared by three simulated picking cells, each with its own API
# key and configuration (deploy/compose/cell-*.toml):
#
#   docker compose -f deploy/compose.yaml up --build
#
# The cells pick simulated bins until stopped (trials back to back, a fresh
# pile each time) and record what they see in their own volume; their
# /status and /metrics are on ports 9091-9093. A real cell swaps the
# simulated camera and arm for devices (see the commented lines of cell-a).
name: latentpick

x-cell: &cell
  image: latentpick:cell-sim
  build:
    context: ..
    dockerfile: deploy/Dockerfile
    target: cell-sim
  command: ["run", "--log-format", "json"]
  depends_on:
    server:
      condition: service_started
  restart: unless-stopped
  read_only: true
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  stop_grace_period: 30s

services:
  server:
    image: latentpick:server
    build:
      context: ..
      dockerfile: deploy/Dockerfile
      target: server
    environment:
      LATENTPICK_API_KEYS_FILE: /run/secrets/api-keys
      LATENTPICK_WORKERS: "2"
      LATENTPICK_LOG_FORMAT: json
    secrets: [api-keys]
    ports:
      - "8080:8080"
      - "50051:50051"
    restart: unless-stopped
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    deploy:
      resources:
        limits:
          cpus: "2"
          memory: 512m # 288 MiB peak in the soak run at 2 workers (src/server/README.md)

  cell-a:
    <<: *cell
    configs:
      - source: cell-a
        target: /etc/latentpick/cell.toml
    secrets: [cell-a-key]
    volumes:
      - cell-a-records:/var/lib/latentpick/records
    ports: ["9091:9090"]
    # A real cell: camera.source = "v4l2:/dev/video0" and robot.port =
    # "/dev/ttyUSB0" in its config, a calibration file, and
    # devices: ["/dev/video0:/dev/video0", "/dev/ttyUSB0:/dev/ttyUSB0"]

  cell-b:
    <<: *cell
    configs:
      - source: cell-b
        target: /etc/latentpick/cell.toml
    secrets: [cell-b-key]
    volumes:
      - cell-b-records:/var/lib/latentpick/records
    ports: ["9092:9090"]

  cell-c:
    <<: *cell
    configs:
      - source: cell-c
        target: /etc/latentpick/cell.toml
    secrets: [cell-c-key]
    volumes:
      - cell-c-records:/var/lib/latentpick/records
    ports: ["9093:9090"]

configs:
  cell-a:
    file: ./compose/cell-a.toml
  cell-b:
    file: ./compose/cell-b.toml
  cell-c:
    file: ./compose/cell-c.toml

secrets:
  api-keys:
    file: ./compose/api-keys.txt
  cell-a-key:
    file: ./compose/cell-a.key
  cell-b-key:
    file: ./compose/cell-b.key
  cell-c-key:
    file: ./compose/cell-c.key

volumes:
  cell-a-records:
  cell-b-records:
  cell-c-records:
