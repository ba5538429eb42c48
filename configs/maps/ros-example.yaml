# An occupancy map in ROS map_server format (trinary), as slam_toolbox or gmapping write it.
# Black = occupied, white = free, grey (205) = unknown; unknown cells are obstacles.
image: ros-example.pgm
resolution: 0.05
origin: [0.0, 0.0, 0.0]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
# prm-ddpg extension: a default query, in metres from the lower-left corner of the image.
start: [1.0, 1.0]
goal: [9.0, 7.0]
