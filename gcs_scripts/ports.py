"""The vehicle's MAVLink ports that the ground-station tools need, as plain numbers.

gcs_scripts speaks MAVLink only and does not import the autopilot, so it keeps its own copy of the port plan
(instance 0); a test keeps it equal to the autopilot's. Instance i adds 10·i to the QGroundControl and TCP
ports and i to the MAVSDK port (PX4's convention).
"""

BASE_QGC_PORT = 14550  # UDP, the vehicle sends to it (QGroundControl, MAVProxy)
BASE_MAVSDK_PORT = 14540  # UDP, the vehicle's second GCS endpoint (MAVSDK)
BASE_TCP_PORT = 5760  # TCP, the vehicle's server
