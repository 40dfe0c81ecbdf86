"""A peer RTDE client for the robot tests: SINTEF's ur_rtde receive interface (PyPI `ur-rtde`)
reads the fake controller and prints one JSON object of what it read.

usage: python ur_rtde_peer.py HOST FREQUENCY [VAR,VAR,...]   (no variables: ur_rtde's own list)
"""
import json
import struct
import sys
import time

import rtde_receive

host, frequency = sys.argv[1], float(sys.argv[2])
variables = sys.argv[3].split(",") if len(sys.argv) > 3 and sys.argv[3] else []
r = rtde_receive.RTDEReceiveInterface(host, frequency, variables)
time.sleep(0.3)
out = {
    "connected": r.isConnected(),
    "timestamp": r.getTimestamp(),
    # the doubles' exact bits, big-endian hex
    "actual_q": [struct.pack(">d", v).hex() for v in r.getActualQ()],
    "actual_TCP_pose": [struct.pack(">d", v).hex() for v in r.getActualTCPPose()],
}
if not variables:
    out["robot_mode"] = r.getRobotMode()
    out["safety_mode"] = r.getSafetyMode()
r.disconnect()
print(json.dumps(out))
