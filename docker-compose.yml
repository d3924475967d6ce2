# The deployment: a Zenoh router (the official image, pinned to the eclipse-zenoh Python
# package of pyproject.toml: 1.10.2), one SAC manager and two simulators built from the
# project's Dockerfile. Every program is a Zenoh *client* of the router and authenticates with
# its own identity (deploy/clients/*.json5); the router's ACL (deploy/router.json5) lets only
# the manager answer simulators and only simulators publish interventions.
#
#   docker compose up --build        # results in ./results, checkpoints in ./checkpoints
#
# Over TLS (its own CA; passwords encrypted on the wire; plain TCP refused):
#
#   python deploy/generate.py --sims 2 --tls --out deploy-tls
#   HYBRID_DEPLOY=./deploy-tls HYBRID_ROUTER=tls/router:7447 docker compose up --build
#
# HYBRID_DEPLOY is the deployment folder mounted at /deploy (default ./deploy, plain TCP with
# demo passwords); HYBRID_ROUTER the endpoint every program connects to.
#
# No Docker engine runs on the development machines: tests/deploy parse this file, check every
# command against the real CLI parsers, and run the same topology as local processes (with
# deploy/router.py standing in for zenohd). See deploy/README.md for many machines.

x-program: &program
  build: .
  image: hybrid-delegation:0.1.0
  environment:
    PYTHONUNBUFFERED: "1"
    RUST_LOG: "warn"
  volumes:
    - ${HYBRID_DEPLOY:-./deploy}:/deploy:ro
    - ./results:/results
  restart: "no"

services:
  router:
    image: eclipse/zenoh:1.10.2
    # The image's entrypoint runs zenohd with these arguments. working_dir: the config's
    # relative dictionary_file (credentials.txt) resolves from here.
    command: ["-c", "/deploy/router.json5"]
    working_dir: /deploy
    volumes:
      - ${HYBRID_DEPLOY:-./deploy}:/deploy:ro
    ports: ["7447:7447"]
    healthcheck:
      # The image is Alpine (busybox): healthy once zenohd listens on 7447.
      test: ["CMD-SHELL", "netstat -ltn | grep -q ':7447 '"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 5s

  manager:
    <<: *program
    depends_on:
      router: { condition: service_healthy }
    command: ["manager-agent", "--manager", "sac", "--manager-config", "/deploy/sac.toml",
              "--seed", "0", "--manager-id", "manager-0", "--prefix", "hdt",
              "--mode", "client", "--connect", "${HYBRID_ROUTER:-tcp/router:7447}",
              "--zenoh-config", "/deploy/clients/manager.json5"]
    volumes:
      - ${HYBRID_DEPLOY:-./deploy}:/deploy:ro
      - ./results:/results
      - ./checkpoints:/checkpoints
    # Stop with SIGINT: the manager saves its checkpoint on a clean exit.
    stop_signal: SIGINT
    stop_grace_period: 30s
    healthcheck:
      # Healthy once its liveliness token is visible through the router (observer identity).
      test: ["CMD", "python", "/deploy/healthcheck.py", "--zenoh-config",
             "/deploy/clients/observer.json5", "--prefix", "hdt", "--alive", "manager/manager-0"]
      interval: 10s
      timeout: 8s
      retries: 6
      start_period: 20s

  sim-0:
    <<: *program
    depends_on:
      manager: { condition: service_healthy }
    command: ["sim-server", "--team", "night1_colorblind1", "--seeds", "0:50",
              "--results", "/results/sim-0.jsonl", "--sim-id", "sim-0", "--prefix", "hdt",
              "--accept-from", "manager-0", "--reply-timeout", "10",
              "--mode", "client", "--connect", "${HYBRID_ROUTER:-tcp/router:7447}",
              "--zenoh-config", "/deploy/clients/sim-0.json5"]
    # --reply-timeout 10: the SAC manager builds its networks at its first decision, which
    # can take seconds on a loaded host; a 2 s timeout would abort (and rerun) that attempt.
    stop_signal: SIGINT
    healthcheck:
      test: ["CMD", "python", "/deploy/healthcheck.py", "--zenoh-config",
             "/deploy/clients/observer.json5", "--prefix", "hdt", "--alive", "sim/sim-0"]
      interval: 10s
      timeout: 8s
      retries: 6
      start_period: 20s

  sim-1:
    <<: *program
    depends_on:
      manager: { condition: service_healthy }
    command: ["sim-server", "--team", "night1_colorblind1", "--seeds", "50:100",
              "--results", "/results/sim-1.jsonl", "--sim-id", "sim-1", "--prefix", "hdt",
              "--accept-from", "manager-0", "--reply-timeout", "10",
              "--mode", "client", "--connect", "${HYBRID_ROUTER:-tcp/router:7447}",
              "--zenoh-config", "/deploy/clients/sim-1.json5"]
    stop_signal: SIGINT
    healthcheck:
      test: ["CMD", "python", "/deploy/healthcheck.py", "--zenoh-config",
             "/deploy/clients/observer.json5", "--prefix", "hdt", "--alive", "sim/sim-1"]
      interval: 10s
      timeout: 8s
      retries: 6
      start_period: 20s
