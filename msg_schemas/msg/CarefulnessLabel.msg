# The classifier's decision on one movement.

uint8 CAREFUL=1
uint8 NOT_CAREFUL=2

# stamp: the frame that ended the movement, so now - stamp at any subscriber is the recognition latency
std_msgs/Header header

builtin_interfaces/Time segment_start  # stamp of the first sample of the movement
builtin_interfaces/Time segment_end    # stamp of the frame that ended the movement
float32 duration                       # movement duration MD [s]
float32 asymmetry                      # AD/MD of the velocity profile [0..1]
uint8 label                            # CAREFUL or NOT_CAREFUL
float32 p_careful                      # probability of the careful class [0..1]
string model_name                      # name of the model that made the decision
string model_hash                      # sha256 of the model weights (hex, first 16 characters)
uint32 sequence                        # sequence number of the segment this label belongs to
