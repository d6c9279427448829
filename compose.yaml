# cellseq planning service (docs/api.md, "Deployment").
#
#   docker compose up                       one service, SQLite store on a volume, :50051
#   docker compose --profile scaled up      PostgreSQL store, 3 replicas behind nginx, :8080
#
# The scaled profile runs as processes in tests/deploy/test_scaled_deployment.py (the same
# deploy/nginx.conf), since the development machines have no Docker engine.
#
# Both publish on the host's loopback only. The planners run as the image's unprivileged
# user, without capabilities, and read request-named files only from the data folder
# (CELLSEQ_DATA, default ./data: its cells/, parts/ and models/), mounted read-only at
# /srv/cellseq, which the image's command serves (--data-dir).
x-planner: &planner
  build: .
  image: cellseq:latest
  user: "10001"
  cap_drop: [ALL]
  security_opt: ["no-new-privileges:true"]
  stop_signal: SIGTERM
  stop_grace_period: 40s  # beyond cellseq serve's 30 s drain
  healthcheck:
    test: ["CMD", "python", "-m", "service.grpc.healthcheck", "127.0.0.1:50051"]
    interval: 10s
    timeout: 5s
    start_period: 60s
    retries: 3

services:
  planner:
    <<: *planner
    environment:
      CELLSEQ_DB: /data/cellseq.db
    volumes:
      - store:/data
      - ${CELLSEQ_DATA:-./data}:/srv/cellseq:ro
    ports:
      - "127.0.0.1:50051:50051"

  postgres:
    profiles: [scaled]
    image: postgres:17
    environment:
      POSTGRES_USER: cellseq
      POSTGRES_PASSWORD: cellseq
      POSTGRES_DB: cellseq
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U cellseq -d cellseq"]
      interval: 5s
      timeout: 3s
      retries: 10

  planner-pg:
    <<: *planner
    profiles: [scaled]
    environment:
      CELLSEQ_DB: postgresql://cellseq:cellseq@postgres:5432/cellseq
      # s without renewal before any replica ends a killed replica's operation ABORTED
      # (cellseq serve --silent-limit; at least 6): the same for every replica
      CELLSEQ_SILENT_LIMIT: "30"
    volumes:
      - ${CELLSEQ_DATA:-./data}:/srv/cellseq:ro
    depends_on:
      postgres:
        condition: service_healthy
    restart: unless-stopped  # a replica that dies comes back; nginx then sends it calls again
    deploy:
      replicas: 3

  nginx:
    profiles: [scaled]
    image: nginx:1.22.1  # the version the deployment test runs (Debian 12's nginx)
    volumes:
      - ./deploy/nginx.conf:/etc/nginx/nginx.conf:ro
      - ./deploy/planners.conf:/etc/nginx/planners.conf:ro
    ports:
      - "127.0.0.1:8080:8080"
    depends_on:
      planner-pg:
        condition: service_healthy
    restart: unless-stopped

volumes:
  store:
  pgdata:
