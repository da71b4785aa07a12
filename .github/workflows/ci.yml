# The same command as the README and .ci/run: `make test` sets up and runs every test.
# Unity: scripts/fetch_unity.sh (Debian's cjson 1.7.15 source from deb.debian.org, pinned SHA-256,
# independent of the runner's Ubuntu apt sources); should no Debian mirror answer, the upstream
# ThrowTheSwitch/Unity v2.6.0 tag is checked out into the same place (build/unity) instead.
name: ci
on: [push, pull_request]
jobs:
  test:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - name: Unity (Debian's cjson source, pinned SHA-256)
        id: unity
        continue-on-error: true
        run: bash scripts/fetch_unity.sh build/unity
      - name: Unity fallback, clean up
        if: steps.unity.outcome == 'failure'
        run: rm -rf build/unity
      - name: Unity fallback (ThrowTheSwitch/Unity v2.6.0)
        if: steps.unity.outcome == 'failure'
        uses: actions/checkout@v4
        with:
          repository: ThrowTheSwitch/Unity
          ref: v2.6.0
          path: build/unity
      - name: make test (sets up apt packages, the pinned venv; Unity is in build/unity)
        run: bash .ci/run
  vcan:
    # SocketCAN exists on GitHub's runners: load vcan and run the vcan tests there.
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - name: Unity (Debian's cjson source, pinned SHA-256)
        id: unity
        continue-on-error: true
        run: bash scripts/fetch_unity.sh build/unity
      - name: Unity fallback, clean up
        if: steps.unity.outcome == 'failure'
        run: rm -rf build/unity
      - name: Unity fallback (ThrowTheSwitch/Unity v2.6.0)
        if: steps.unity.outcome == 'failure'
        uses: actions/checkout@v4
        with:
          repository: ThrowTheSwitch/Unity
          ref: v2.6.0
          path: build/unity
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
