# A movement found by threshold segmentation of V(t): the sequence the classifier receives.

# stamp: the frame that ended the movement (first sample with V below tau)
std_msgs/Header header

builtin_interfaces/Time start   # stamp of the first sample with V above tau
builtin_interfaces/Time end     # stamp of the sample that ended the movement (V below tau)
float32 sample_period           # nominal sampling period of the series [s] (1/15 at 15 Hz)
float32[] speed                 # V(t) samples from start (inclusive) to end (exclusive) [px/s]
float32 asymmetry               # AD/MD: index of the peak over the number of samples [0..1] (paper Eq. 2)
uint32 sequence                 # running count of segments published since the node started
