#!/bin/sh
# Stands in for the ArduCopter SITL binary in tests/gcs/test_ardupilot_backend.py: sitl-stub takes
# the binary's command line for one instance (-I, --sysid, --home, --speedup, --defaults, --model;
# TCP 5760+10*I). What the real firmware has and the stub's default lacks, or the other way round,
# is set here: no lockstep (the binary has none), no ground destination, a short EKF start-up
# (FAKE_ARDUCOPTER_EKF_S, the tests' 40 s -> a few s) and its own UDP ports out of the way.
here=$(dirname "$0")
root=$(cd "$here/../../.." && pwd)
instance=0
sysid=1
prev=""
for a in "$@"; do
  if [ "$prev" = "-I" ] || [ "$prev" = "--instance" ]; then instance=$a; fi
  if [ "$prev" = "--sysid" ]; then sysid=$a; fi
  prev=$a
done
# (a binary that dies mid-mission: the test kills this process, its pid in the run's pids.json, at a
# point of the mission; exec keeps the pid the orchestrator started)
# FAKE_ARDUCOPTER_CONFIG: the mission the stand-in simulates (its field, origin, start-up), relative
# to the checkout or absolute; the real binary needs none (default: the stub's, configs/case1.toml)
config=""
if [ -n "${FAKE_ARDUCOPTER_CONFIG:-}" ]; then
  case "$FAKE_ARDUCOPTER_CONFIG" in
    /*) config="--config $FAKE_ARDUCOPTER_CONFIG" ;;
    *) config="--config $root/$FAKE_ARDUCOPTER_CONFIG" ;;
  esac
fi
exec "${FAKE_ARDUCOPTER_PYTHON:-$root/.venv/bin/python}" -m sitl_stub.cli "$@" $config \
  --set sitl.lockstep=false --set "sitl.ekf_ready_s=${FAKE_ARDUCOPTER_EKF_S:-3}" --ground "" \
  --base-port $((${FAKE_ARDUCOPTER_UDP_BASE:-31000} + 100 * instance))
