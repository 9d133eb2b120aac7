//! sitl_mock: mock PX4 and ArduPilot flight controllers over MAVLink 2 / UDP (see issue 3).
