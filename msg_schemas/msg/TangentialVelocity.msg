# One sample of the 15 Hz feature series: velocity of the moving region of the image.

# stamp: the later frame of the optical-flow pair; frame_id: the camera frame
std_msgs/Header header

float32 u                # mean horizontal flow over the moving region [px/s], image x to the right
float32 v                # mean vertical flow over the moving region [px/s], image y downwards
float32 speed            # tangential velocity V = sqrt(u^2 + v^2 + dt^2) [px/s] (paper Eq. 1)
float32 dt               # time between the two frames of the flow pair [s]
float32 moving_fraction  # fraction of the 320x240 image counted as moving [0..1]
float32 speed_all        # V over every moving blob where region.follow_radius kept only some, else = speed [px/s]
                         # (segmentation.follow_fallback reads it; 0 from a publisher that does not fill it)
