# TipOffsetStatus: arc_fitter's answer to one tip-offset click (tip_click), accepted or refused and why.
# Topic: tip_offset_status (reliable, transient-local QoS: a late subscriber gets the latest answer),
# one message per tip_click received (a repeat of a click, same stamp and point, is answered again
# with the same answer and not applied twice), from arc_fitter.
# Frame: the offset is in the end-effector marker's own frame (mm; x along corner 0 -> 1, as in the
# tip-offset file); the click in image pixels (u right, v down). Time: ROS time, s.
# The human-readable reason goes to arc_fitter's log; here it is numeric.

uint8 REASON_NONE=0           # accepted: the offset below is in use
uint8 REASON_NO_EE_MARKER=1   # no end-effector marker seen yet: nothing to measure the offset in
uint8 REASON_ALREADY_GROWN=2  # module 1 has already grown; click while the arm is fully shrunk
uint8 REASON_INVALID_CLICK=3  # the click is unusable (non-finite, bad stamp, not mappable into the marker plane)

std_msgs/Header header              # stamp: time the click was judged; frame_id: the click's frame_id
builtin_interfaces/Time click_stamp # header.stamp of the click answered, exactly (zero if the click's own was invalid)
float64 click_u                     # px, the click's u as received (0 if it was not finite)
float64 click_v                     # px, the click's v as received (0 if it was not finite)
bool accepted                       # true = the offset is set, false = refused (see reason)
uint8 reason                        # one of the REASON_* constants above (REASON_NONE when accepted)
uint8 module                        # index of the module whose tip offset this is, 0-based
float64 offset_x_mm                 # mm, tip offset x in the EE marker frame (0 when refused)
float64 offset_y_mm                 # mm, tip offset y in the EE marker frame (0 when refused)
bool saved                          # true = written to tip_offset_file; false = refused, no file set, or the write failed
