# SimFault: one fault for arm_simulator to inject into its simulated camera (the fault soak, doc/soak.md).
# Topic: sim/fault (reliable QoS), to arm_simulator; echoed on sim/fault_events (reliable QoS) once
# scheduled, with header.stamp set to the capture stamp the fault starts at. Simulation only: a real
# camera has no such input. Time: ROS time, s (capture stamps, as in MarkerPoses and camera/image_raw).

uint8 KIND_OCCLUDE_EE=1      # the end-effector marker is not seen
uint8 KIND_OCCLUDE_BASE=2    # the base marker is not seen
uint8 KIND_DROP_FRAMES=3     # no frame is delivered at all
uint8 KIND_FREEZE_CAMERA=4   # the last delivered frame is delivered again and again, with new stamps
uint8 KIND_STAMP_JUMP=5      # every capture stamp is off by value s (the camera's clock jumped)

std_msgs/Header header   # sim/fault: ignored (the fault starts at the next frame); sim/fault_events: its start
uint8 kind               # one of the KIND_* constants above
float64 duration_s       # s, how long the fault lasts, in (0, 60]
float64 value            # KIND_STAMP_JUMP: s added to each capture stamp, |value| <= 3600; otherwise 0
