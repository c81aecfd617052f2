# Dense optical flow between two frames of the 15 Hz series, in px/s (optical_flow -> velocity).

# stamp: the later frame of the pair
std_msgs/Header header

builtin_interfaces/Time previous_stamp  # the earlier frame of the pair
float32 dt                              # time between the two frames [s]
uint32 width                            # [px]
uint32 height                           # [px]
# Layout of data: "16FC2" (what optical_flow publishes: IEEE half floats) or "32FC2" (float32).
# Half floats keep the field at 307 kB for 320x240, under Fast DDS's 512 kB shared-memory segment; a
# 614 kB float32 field falls back to fragmented UDP and costs ~10 ms more per hop (README, Benchmarks).
string encoding
# width * height * 2 little-endian values, row-major, (horizontal, vertical) per pixel [px/s]
uint8[] data
