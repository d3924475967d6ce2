# A first version: a Zenoh router, one manager and one simulator in client mode.
# (No Docker engine runs on the development machines; tests run the same commands as processes.)
services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["--cfg", "scouting/multicast/enabled:false", "-l", "tcp/0.0.0.0:7447"]
    ports: ["7447:7447"]

  manager:
    build: .
    image: hybrid-delegation:latest
    depends_on: [router]
    command: ["manager-agent", "--manager", "random", "--seed", "0", "--manager-id", "manager-0",
              "--mode", "client", "--connect", "tcp/router:7447"]

  sim:
    build: .
    image: hybrid-delegation:latest
    depends_on: [router, manager]
    command: ["sim-server", "--team", "night1_colorblind1", "--seeds", "0:50",
              "--results", "/results/sim-0.jsonl", "--sim-id", "sim-0",
              "--mode", "client", "--connect", "tcp/router:7447"]
    volumes: ["./results:/results"]
