# The same command as the README and .ci/run: `make test` sets up and runs every test.
name: ci
on: [push, pull_request]
jobs:
  test:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - name: make test (sets up apt packages, the pinned venv, Unity)
        run: bash .ci/run
  vcan:
    # SocketCAN exists on GitHub's runners: load vcan and run the vcan tests there.
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - name: load vcan
        run: |
          sudo apt-get update -qq
          sudo apt-get install -y -qq linux-modules-extra-$(uname -r) can-utils
          sudo modprobe vcan
          sudo ip link add dev vcan0 type vcan
          sudo ip link set up vcan0
      - name: set up
        run: make setup
      - name: vcan tests (two-process real-time SIL over SocketCAN)
        run: make test-vcan
