"""The tendon actuators: the wire protocol, channel mapping, the host serial link and the board emulator."""
