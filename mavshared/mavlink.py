"""pymavlink, MAVLink 2 first: the one place that sets ``MAVLINK20`` before pymavlink is imported.

pymavlink's ``mavutil`` picks its dialect and wire version from the environment when it is first imported
(``mavutil.set_dialect``, pymavlink/mavutil.py): without ``MAVLINK20=1`` it speaks MAVLink 1, which has no
``mission_type`` field and no signing. Every module of ours imports pymavlink from here, so the order of imports
never decides the protocol version.
"""

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402  (after MAVLINK20, which it reads at import)
from pymavlink.dialects.v20 import ardupilotmega, common  # noqa: E402

__all__ = ["ardupilotmega", "common", "mavutil"]
