"""Control devices: the control state, mappings, the serial remote, gamepad, keyboard, autopilot."""
