# The classifier's decision on one movement: final (carefulness/labels) or provisional while it is under way
# (carefulness/early_labels).

uint8 CAREFUL=1
uint8 NOT_CAREFUL=2

# status: what kind of decision this is. FINAL labels are published on carefulness/labels once per movement;
# PROVISIONAL and CANCELLED labels on carefulness/early_labels. A provisional series is identified by
# segment_start; it ends with the FINAL label of that movement, or with one CANCELLED label when the movement
# was aborted (a gap, a reset, a restart, too short, too long) and no final label will come.
uint8 FINAL=0
uint8 PROVISIONAL=1
uint8 CANCELLED=2

# stamp: the frame that ended the movement (FINAL) or the newest sample seen (PROVISIONAL, CANCELLED), so
# now - stamp at any subscriber is the recognition latency
std_msgs/Header header

builtin_interfaces/Time segment_start  # stamp of the first sample of the movement
builtin_interfaces/Time segment_end    # stamp of the frame that ended the movement (PROVISIONAL: newest sample)
float32 duration                       # movement duration MD [s] (PROVISIONAL: so far)
float32 asymmetry                      # AD/MD of the velocity profile [0..1] (PROVISIONAL: of the samples so far)
uint8 label                            # CAREFUL or NOT_CAREFUL (0 on a CANCELLED label)
float32 p_careful                      # probability of the careful class [0..1] (0.5 on a CANCELLED label)
string model_name                      # name of the model that made the decision
string model_hash                      # sha256 of the model weights (hex, first 16 characters)
uint32 sequence                        # sequence number of the segment this label belongs to (0 unless FINAL)
uint8 status                           # FINAL, PROVISIONAL or CANCELLED
float32 elapsed                        # time from segment_start to header.stamp [s]
