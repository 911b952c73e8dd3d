# zencomp as containers: `docker compose up` runs the robot stack (router, sim, lidar,
# controller, the task's evaluator) and the web view at http://127.0.0.1:8080/; any Zenoh
# client on this host reaches the router at tcp/127.0.0.1:7447. The services and their
# settings are those of services/up/stack.py (tests/test_stack.py holds this file to it).
# Profiles add the rest of the product:
#   doors      the camera, for the two-room door task:
#              ZENCOMP_TASK=doors ZENCOMP_WORLD=two_rooms docker compose --profile doors up
#   localiser  the LiDAR localiser (ZENCOMP_TASK=localise-static for its evaluator)
#   joystick   a Linux joystick at /dev/input/js0 drives the robot
#   foxglove   the Foxglove / Lichtblick bridge on ws://127.0.0.1:8765
#   ros2       the robot as a ROS 2 node (rmw_zenoh's keys) on the router at 7447;
#              ROS_DOMAIN_ID and ZENCOMP_ROS_NAMESPACE set its domain and namespace
#   record     records robot/** into ./results/recording.mcap
#   cluster    a Dask scheduler (dashboard on http://127.0.0.1:8787/) and campaign workers:
#     docker compose --profile cluster up -d --scale worker=2
#     zencomp campaign --worlds simple,box1 --cluster tcp://127.0.0.1:8786
# Settings come from the environment (see the README); results land in ./results.
# The bus is secured (docs/security.md): the `bus` start step writes fresh logins for every
# role into the `bus` volume, each service logs in as its role on the stack router, and the
# public router on 7447 lets anyone watch everything and put only what an operator may.
# ZENCOMP_ZENOH_PROFILE=open runs the same routers with no logins: anyone may put anything.
x-service: &service
  image: ${ZENCOMP_IMAGE:-zencomp:latest}
  build:
    context: .
    args:
      BASE_IMAGE: ${BASE_IMAGE:-python:3.11-slim}
  init: true
  user: "${ZENCOMP_UID:-10001}:${ZENCOMP_GID:-10001}"
  stop_grace_period: 3s
  restart: on-failure
  healthcheck:
    # this service's liveliness token is visible on the bus (see `zencomp health`)
    test: ["CMD", "zencomp", "health"]
    interval: ${ZENCOMP_HEALTH_INTERVAL:-30s}
    timeout: 5s
    start_period: 15s
    retries: 3
  environment: &env
    ZENOH_MODE: client
    ZENOH_CONNECT: ""  # each role's file names the stack router's socket in the bus volume
    ZENCOMP_ROBOT: ${ZENCOMP_ROBOT:-r0}
    ZENCOMP_WORLD: ${ZENCOMP_WORLD:-box1}
    ZENCOMP_SEED: ${ZENCOMP_SEED:-0}
    ZENCOMP_SPEED: ${ZENCOMP_SPEED:-1}
    ZENCOMP_TASK: ${ZENCOMP_TASK:-coverage}
    ZENCOMP_BEHAVIOUR: ${ZENCOMP_BEHAVIOUR:-}
    ZENCOMP_PRESET: ${ZENCOMP_PRESET:-}
    ZENCOMP_CONTROLLER: ${ZENCOMP_CONTROLLER:-}
    ZENCOMP_DURATION: ${ZENCOMP_DURATION:-180}
    ZENCOMP_ESTIMATOR_PRESET: ${ZENCOMP_LOCALISER_PRESET:-robust}
    ZENCOMP_INITIAL: ${ZENCOMP_INITIAL:-start}
    ZENCOMP_START: ${ZENCOMP_START:-default}
    ZENCOMP_RESULTS: /results
  volumes:
    - bus:/run/zencomp:ro

# started with the routers, not after their health checks: every client retries its
# connection (every 250 ms at first), so the services import and load their worlds meanwhile
x-after-router: &after_router
  stack-bus:
    condition: service_started

services:
  # the public router: anyone's, with no login (services.up.access explains the two)
  router:
    <<: *service
    depends_on:
      bus:
        condition: service_completed_successfully
    command: ["python", "-m", "services.router", "--zenoh-config",
              "/run/zencomp/public-router.json5", "--listen=tcp/0.0.0.0:7447",
              "--listen=unixsock-stream//run/zencomp/public.sock"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: router
    volumes:
      - bus:/run/zencomp
    healthcheck:
      # a bare TCP connect: cheap enough to run every second for start-up ordering
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 1)"]
      interval: 5s
      timeout: 4s
      retries: 20
      start_period: 5s
    ports:
      - "${ZENCOMP_ROUTER_BIND:-127.0.0.1}:${ZENCOMP_ROUTER_PORT:-7447}:7447"

  # the stack router: every service logs in here as its role, over the volume's unix socket
  stack-bus:
    <<: *service
    depends_on:
      router:
        condition: service_started
    command: ["python", "-m", "services.router", "--zenoh-config",
              "/run/zencomp/stack-router.json5",
              "--listen=unixsock-stream//run/zencomp/stack.sock",
              "--connect=unixsock-stream//run/zencomp/public.sock"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: stack-bus
    volumes:
      - bus:/run/zencomp
    healthcheck:
      test: ["CMD", "python3", "-c", "import socket; s = socket.socket(socket.AF_UNIX); s.settimeout(1); s.connect('/run/zencomp/stack.sock')"]
      interval: 5s
      timeout: 4s
      retries: 20
      start_period: 5s

  sim:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.sim"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: sim
      ZENOH_CONFIG: /run/zencomp/sim.json5

  lidar:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.lidar"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: lidar
      ZENOH_CONFIG: /run/zencomp/sensor.json5

  camera:
    <<: *service
    depends_on: *after_router
    profiles: ["doors"]
    command: ["python", "-m", "services.camera"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: camera
      ZENOH_CONFIG: /run/zencomp/sensor.json5

  controller:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.controller"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: controller
      ZENOH_CONFIG: /run/zencomp/controller.json5

  localiser:
    <<: *service
    depends_on: *after_router
    profiles: ["localiser"]
    command: ["python", "-m", "services.localiser"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: localiser
      ZENOH_CONFIG: /run/zencomp/localiser.json5

  evaluator:
    <<: *service
    depends_on: &after_results
      <<: *after_router
      results:
        condition: service_completed_successfully
    command: ["python", "-m", "services.evaluator"]
    environment:
      <<: *env
      # its liveliness token is its task's evaluator name: coverage, crossing or accuracy
      ZENCOMP_SERVICE: evaluator
      ZENOH_CONFIG: /run/zencomp/evaluator.json5
    volumes:
      - bus:/run/zencomp:ro
      - ${ZENCOMP_RESULTS_DIR:-./results}:/results

  viewer:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.viewer", "--bind", "0.0.0.0", "--port", "8080"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: viewer
      ZENOH_CONFIG: /run/zencomp/viewer.json5
    ports:
      - "${ZENCOMP_VIEWER_BIND:-127.0.0.1}:${ZENCOMP_VIEWER_PORT:-8080}:8080"

  joystick:
    <<: *service
    depends_on: *after_router
    profiles: ["joystick"]
    command: ["python", "-m", "services.joystick"]
    # joystick devices are readable by every user (mode 0664) on common distributions;
    # where they are not, ZENCOMP_INPUT_GID names the host's input group (a number)
    devices:
      - ${ZENCOMP_JOYSTICK:-/dev/input/js0}:/dev/input/js0
    group_add: ["${ZENCOMP_INPUT_GID:-10001}"]
    environment:
      <<: *env
      ZENCOMP_JOYSTICK: /dev/input/js0
      ZENCOMP_SERVICE: joystick
      ZENOH_CONFIG: /run/zencomp/operator.json5

  foxglove:
    <<: *service
    depends_on: *after_router
    profiles: ["foxglove"]
    command: ["python", "-m", "services.foxglove", "--bind", "0.0.0.0", "--port", "8765"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: foxglove
      ZENOH_CONFIG: /run/zencomp/foxglove.json5
    ports:
      - "${ZENCOMP_FOXGLOVE_BIND:-127.0.0.1}:${ZENCOMP_FOXGLOVE_PORT:-8765}:8765"

  ros2:
    <<: *service
    depends_on: *after_router
    profiles: ["ros2"]
    command: ["python", "-m", "services.ros2"]
    environment:
      <<: *env
      ROS_DOMAIN_ID: ${ROS_DOMAIN_ID:-0}
      ZENCOMP_ROS_NAMESPACE: ${ZENCOMP_ROS_NAMESPACE:-/}
      ZENCOMP_SERVICE: ros2
      ZENOH_CONFIG: /run/zencomp/ros2.json5

  record:
    <<: *service
    depends_on: *after_results
    profiles: ["record"]
    command: ["python", "-m", "services.record", "--out", "/results/recording.mcap"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: record
      ZENOH_CONFIG: /run/zencomp/record.json5
    volumes:
      - bus:/run/zencomp:ro
      - ${ZENCOMP_RESULTS_DIR:-./results}:/results

  # a start step, not a service: as root, writes this run's logins and the routers' access
  # control into the bus volume for the services' user (ZENCOMP_ZENOH_PROFILE=open: none)
  bus:
    image: ${ZENCOMP_IMAGE:-zencomp:latest}
    user: "0:0"
    network_mode: none
    restart: "no"
    command: ["python", "-m", "services.up.bus_volume", "/run/zencomp",
              "${ZENCOMP_ZENOH_PROFILE:-secured}", "${ZENCOMP_UID:-10001}",
              "${ZENCOMP_GID:-10001}"]
    volumes:
      - bus:/run/zencomp

  # a start step, not a service: as root, hands a results folder Docker made for the mount
  # to the services' user, or says in one line why they could not write it (then the
  # evaluator and the recorder do not start)
  results:
    image: ${ZENCOMP_IMAGE:-zencomp:latest}
    user: "0:0"
    network_mode: none
    restart: "no"
    command: ["python", "-m", "services.up.results_owner", "/results", "${ZENCOMP_UID:-10001}",
              "${ZENCOMP_GID:-10001}"]
    volumes:
      - ${ZENCOMP_RESULTS_DIR:-./results}:/results

  # the cluster profile: a Dask scheduler and zencomp workers for campaigns run from the host,
  #   docker compose --profile cluster up -d --scale worker=2
  #   zencomp campaign ... --cluster tcp://127.0.0.1:8786
  # (results are written by the submitting `zencomp campaign`, on the host)
  scheduler:
    <<: *service
    profiles: ["cluster"]
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    ports:
      - "127.0.0.1:${ZENCOMP_SCHEDULER_PORT:-8786}:8786"
      - "127.0.0.1:${ZENCOMP_DASHBOARD_PORT:-8787}:8787"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2)"]
      interval: 5s
      timeout: 3s
      retries: 10
    environment:
      ZENCOMP_SERVICE: scheduler

  worker:
    <<: *service
    profiles: ["cluster"]
    depends_on:
      scheduler:
        condition: service_healthy
    # one worker process per container, one trial at a time; scale with --scale worker=N
    command: ["zencomp", "worker", "tcp://scheduler:8786", "--processes", "1"]
    healthcheck:
      disable: true
    environment:
      ZENCOMP_SERVICE: worker

volumes:
  bus:  # this run's bus: the routers' configs, every role's login, the stack router's socket
