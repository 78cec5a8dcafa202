# Obstacles: axis-aligned rectangles in the image that the desired shape must keep clear of
# (doc/design.md §4: the IK keeps the whole body clearance_px away from every obstacle).
# Topic: obstacles (reliable, transient local QoS: a late subscriber gets the current set),
# from reference_tool (drawn on the page) or a lab's own tool; an empty set clears them.
# Frame: image pixels (u right, v down). Time: ROS time, s.
# Every array has exactly n_obstacles elements; u_min < u_max and v_min < v_max.

std_msgs/Header header   # stamp: time the set was made; frame_id: camera optical frame
uint8 n_obstacles    # number of rectangles = length of each array below
float64[] u_min      # px, left edge of each rectangle
float64[] v_min      # px, top edge of each rectangle
float64[] u_max      # px, right edge of each rectangle
float64[] v_max      # px, bottom edge of each rectangle
