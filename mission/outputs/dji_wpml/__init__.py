"""DJI WPML export (``mission export --format kmz``): the KMZ DJI Pilot 2 and FlightHub 2 import.

``products`` (drone and payload enums, gimbal ranges), ``wayline`` (Plan -> waypoints and actions),
``documents`` (template.kml, waylines.wpml), ``kmz`` (the archive, written atomically).
"""
