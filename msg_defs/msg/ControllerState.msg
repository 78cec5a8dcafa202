# ControllerState: what the adaptive servo decided in one control step (doc/design.md §3).
# Topic: controller_state (reliable QoS), one message per control step, from servo_controller.
# Units: features in image px and 1/px, tendon lengths in mm. Time: ROS time, s.
# Channel order of the 2-element arrays: [tendon 1, tendons 2+3] of the active module (all false while
# aligning the tip, when every module's channels move).

uint8 STATUS_OK=0               # servoing normally
uint8 STATUS_STALE=1            # no fresh measurement within max_measurement_age_s; command is zero
uint8 STATUS_INVALID=2          # the newest measurement or reference is unusable; command is zero
uint8 STATUS_NO_TENDON_STATE=3  # tendon lengths unknown while limits are enforced; command is zero
uint8 STATUS_INACTIVE=4         # the servo has no active module; command is zero
uint8 STATUS_HOLD=5             # holding on request (paused, or the final shape reached)
uint8 STATUS_SWITCHING=6        # the active module is being switched; command is zero
uint8 STATUS_STOPPED=7          # stopped by the user or an error; command is zero
uint8 STATUS_ALIGNING=8         # growth done; every channel servos the measured tip pose onto the goal
uint8 STATUS_SHRINKING=9        # retracting the active module to shrunk before a new goal (tendon space)

std_msgs/Header header        # stamp: time of the command this state belongs to; frame_id: camera optical frame
builtin_interfaces/Time measurement_stamp  # capture stamp of the features used (zero if none yet)
uint8 active               # index of the active module, 0-based
float64 error_s            # px, e_s = s - s_ref (predicted to the command time)
float64 error_kappa        # 1/px, e_kappa = kappa - kappa_ref (predicted to the command time)
float64[4] jacobian        # row-major [ds/dl1, ds/dl23, dk/dl1, dk/dl23], px/mm and 1/px/mm
bool[2] saturated          # per channel, true = speed-saturated or clipped at a tendon limit
bool[2] at_limit           # per channel, true = clipped at a tendon limit
bool updated               # true = the Jacobian was updated (Broyden step) in this control step
uint8 status               # one of the STATUS_* constants above
bool tip_valid             # true = the two tip errors below were measured (newest features); false = unknown (0)
float64 tip_error_px       # px, measured end-effector point to the committed goal point
float64 tip_error_deg      # deg, |measured end-effector heading - goal heading|
