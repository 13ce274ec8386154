# docker compose -f docker/compose.yaml up --build
# The server, and a load-test client that waits for it to be healthy.
services:
  server:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: equidiff-serve:latest
    ports:
      - "50051:50051"
      - "9090:9090"
    # Threads: every CPU the container may use (affinity and CPU quota), unless flags say.
    command: ["--max_batch_rows", "320"]
    # docker stops with SIGTERM, then SIGKILL after 10 s by default: leave room for the lame duck
    # (--lame_duck_seconds, 5 s) and the drain (--drain_seconds, 10 s) (docs/serving.md#drain).
    stop_grace_period: 20s
  loadtest:
    image: equidiff-serve:latest
    depends_on:
      server:
        condition: service_healthy
    entrypoint: ["/usr/local/bin/equidiff_client", "load", "--address", "server:50051",
                 "--data", "/data/us101-test.safetensors", "--sampler", "ddim", "--ddim_steps", "20",
                 "--sweep", "1,2,4,8", "--duration", "20"]
    volumes:
      # A dataset file from `build_dataset` (docs/data.md#output).
      - ../build/datasets:/data:ro
