# Reference: the growing reference f* = [s_ref, kappa_ref] and its rate for the active module
# (doc/design.md §4).
# Topic: reference (reliable QoS), one message per reference period, from reference_generator.
# Frame: image pixels. Time: ROS time, s.

uint8 PHASE_IDLE=0        # no goal, or growing not started; the servo holds
uint8 PHASE_GROWING=1     # the reference of the active module is moving towards its target
uint8 PHASE_SETTLING=2    # the reference reached its target; waiting for the switch rule
uint8 PHASE_SWITCHING=3   # the active module is done; the next one is being activated
uint8 PHASE_HOLDING=4     # every module reached its target; holding the final shape
uint8 PHASE_PAUSED=5      # growing paused by the user; the reference stands still
uint8 PHASE_SHRINKING=6   # a new goal while grown: module `active` retracts to shrunk (the last first)

std_msgs/Header header   # stamp: time the reference is for; frame_id: camera optical frame
uint8 active             # index of the active module, 0-based
float64 s_ref            # px, reference arc length of the active module
float64 kappa_ref        # 1/px, reference signed curvature of the active module
float64 s_dot_ref        # px/s, rate of s_ref (feedforward)
float64 kappa_dot_ref    # 1/px/s, rate of kappa_ref (feedforward; 0 while growing along a circle)
uint8 phase              # one of the PHASE_* constants above
uint8 n_modules          # number of modules of the desired shape
