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
# ZENCOMP_ZENOH_PROFILE=acl makes every service log in with its own user and the router
# enforce who may publish what (docs/zenoh/acl/).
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
    ZENOH_CONNECT: tcp/router:7447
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
    - ${ZENOH_CONFIG_DIR:-./docs/zenoh}:/etc/zencomp:ro

# started with the router, not after its health check: every client retries its connection
# (every 250 ms at first), so the services import and load their worlds while it starts
x-after-router: &after_router
  router:
    condition: service_started

services:
  router:
    <<: *service
    command: ["python", "-m", "services.router", "--listen", "tcp/0.0.0.0:7447"]
    environment:
      <<: *env
      ZENOH_CONNECT: ""
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/router.json5
      ZENCOMP_SERVICE: router
    healthcheck:
      # a bare TCP connect: cheap enough to run every second for start-up ordering
      test: ["CMD", "python3", "-c", "import socket; socket.create_connection(('127.0.0.1', 7447), 1)"]
      interval: 1s
      timeout: 4s
      retries: 20
      start_period: 5s
    ports:
      - "${ZENCOMP_ROUTER_BIND:-127.0.0.1}:${ZENCOMP_ROUTER_PORT:-7447}:7447"

  sim:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.sim"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: sim
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/sim.json5

  lidar:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.lidar"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: lidar
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/sensor.json5

  camera:
    <<: *service
    depends_on: *after_router
    profiles: ["doors"]
    command: ["python", "-m", "services.camera"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: camera
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/sensor.json5

  controller:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.controller"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: controller
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/controller.json5

  localiser:
    <<: *service
    depends_on: *after_router
    profiles: ["localiser"]
    command: ["python", "-m", "services.localiser"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: localiser
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/localiser.json5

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
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/evaluator.json5
    volumes:
      - ${ZENOH_CONFIG_DIR:-./docs/zenoh}:/etc/zencomp:ro
      - ${ZENCOMP_RESULTS_DIR:-./results}:/results

  viewer:
    <<: *service
    depends_on: *after_router
    command: ["python", "-m", "services.viewer", "--bind", "0.0.0.0", "--port", "8080"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: viewer
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/${ZENCOMP_VIEWER_ROLE:-viewer}.json5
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
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/operator.json5

  foxglove:
    <<: *service
    depends_on: *after_router
    profiles: ["foxglove"]
    command: ["python", "-m", "services.foxglove", "--bind", "0.0.0.0", "--port", "8765"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: foxglove
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/operator.json5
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
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/ros2.json5

  record:
    <<: *service
    depends_on: *after_results
    profiles: ["record"]
    command: ["python", "-m", "services.record", "--out", "/results/recording.mcap"]
    environment:
      <<: *env
      ZENCOMP_SERVICE: record
      ZENOH_CONFIG: /etc/zencomp/${ZENCOMP_ZENOH_PROFILE:-open}/viewer.json5
    volumes:
      - ${ZENOH_CONFIG_DIR:-./docs/zenoh}:/etc/zencomp:ro
      - ${ZENCOMP_RESULTS_DIR:-./results}:/results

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
