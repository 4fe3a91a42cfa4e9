#!/usr/bin/env bash
# Start a boat for usv-guidance: the built-in mock SITL or real ArduPilot Rover SITL (motorboat),
# wired the same way so nothing else changes when you switch:
#
#   TCP  127.0.0.1:5760+10*I   the autopilot's first port (mock: its master link; real: MAVProxy
#                              holds it, and SITL's SERIAL1 tcp:127.0.0.1:5762+10*I is free)
#   UDP  127.0.0.1:14550+10*I  a ground station (QGroundControl, MAVProxy) listens here
#   UDP  127.0.0.1:14551+10*I  the guidance service listens here:  --connect udpin:0.0.0.0:14551
#
# Usage:  sitl/start.sh mock|real SCENARIO.yaml [-I N] [-S SPEEDUP] [-- extra args]
#   mock: extra args go to `usv-guidance sim` (e.g. --preset realistic --truth out.jsonl)
#   real: needs ARDUPILOT_HOME (an ardupilot checkout); extra args go to sim_vehicle.py
#         (e.g. --console --map). The boat starts at the scenario's start, facing its first goal.
set -euo pipefail

usage() { sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 2; }
[[ $# -ge 2 ]] || usage
kind=$1; scenario=$2; shift 2
instance=0; speedup=1
while [[ $# -gt 0 ]]; do
  case $1 in
    -I) instance=$2; shift 2 ;;
    -S) speedup=$2; shift 2 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
here=$(cd "$(dirname "$0")" && pwd)
python=${PYTHON:-python3}
[[ -x "$here/../.venv/bin/python" ]] && python="$here/../.venv/bin/python"
gcs_port=$((14550 + 10 * instance))
svc_port=$((14551 + 10 * instance))

case $kind in
  mock)
    exec "$python" -m usv_guidance.cli sim "$scenario" --instance "$instance" \
      --speedup "$speedup" --master "tcpin:0.0.0.0:$((5760 + 10 * instance))" \
      --out "udpout:127.0.0.1:$gcs_port" --out "udpout:127.0.0.1:$svc_port" "$@"
    ;;
  real)
    : "${ARDUPILOT_HOME:?set ARDUPILOT_HOME to your ardupilot checkout}"
    # -l LAT,LON,ALT,HEADING from the scenario (origin + start offset, ArduPilot's flat earth)
    location=$("$python" - "$scenario" <<'PY'
import math, sys
from usv_guidance.geo import ned_to_latlon
from usv_guidance.scenario import DEFAULT_ORIGIN, load_scenario
s = load_scenario(sys.argv[1])
o = s.origin or DEFAULT_ORIGIN
lat, lon = ned_to_latlon(s.start[0], s.start[1], o.lat, o.lon)
d = s.goals[0] - s.start
hdg = math.degrees(math.atan2(d[1], d[0])) % 360
print(f"{float(lat):.8f},{float(lon):.8f},{o.alt:.1f},{hdg:.0f}")
PY
)
    cd "$ARDUPILOT_HOME/Rover"
    exec ../Tools/autotest/sim_vehicle.py -v Rover -f motorboat -I "$instance" -S "$speedup" \
      -l "$location" --add-param-file="$here/boat.parm" -w \
      --out="udp:127.0.0.1:$gcs_port" --out="udp:127.0.0.1:$svc_port" "$@"
    ;;
  *) usage ;;
esac
