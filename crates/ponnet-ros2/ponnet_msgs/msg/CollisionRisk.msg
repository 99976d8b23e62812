# ponnet_msgs/msg/CollisionRisk: PonNet's answer for one RGB-D pair.
# Part of the ROS 2 interface package ponnet_msgs (this folder's parent): build it with colcon.

# The RGB image's header (stamp and frame of the scored frame).
std_msgs/Header header
# Calibrated probability that placing the target in roi causes a damaging collision.
float32 p_dc
# p_dc >= threshold: do not place here.
bool damaging_collision
# The checkpoint's operating point (chosen for a target false-negative rate).
float32 threshold
# The placing area that was scored, in the RGB image.
sensor_msgs/RegionOfInterest roi
