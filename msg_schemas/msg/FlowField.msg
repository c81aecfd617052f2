# Dense optical flow between two frames of the 15 Hz series, in px/s (optical_flow -> velocity).

# stamp: the later frame of the pair
std_msgs/Header header

builtin_interfaces/Time previous_stamp  # the earlier frame of the pair
float32 dt                              # time between the two frames [s]
uint32 width                            # [px]
uint32 height                           # [px]
# width * height * 2 little-endian float32, row-major, (horizontal, vertical) per pixel [px/s]
uint8[] data
