"""MAVLink on the wire: the endpoint over UDP/TCP, telemetry streams, STATUSTEXT, a lossy relay."""
