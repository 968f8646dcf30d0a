import os

os.environ.setdefault("MAVLINK20", "1")  # pymavlink reads it at import: MAVLink 2 with mission_type fields
