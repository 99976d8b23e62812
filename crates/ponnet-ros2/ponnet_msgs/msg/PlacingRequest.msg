# ponnet_msgs/msg/PlacingRequest: what the robot is about to place, and where.
# The node scores every following RGB-D pair with it, until the next request.

# The placing area in the RGB image.
sensor_msgs/RegionOfInterest roi
# Target size in metres.
float32 target_width
float32 target_height
float32 target_length
# Camera height above the floor in metres.
float32 camera_height
