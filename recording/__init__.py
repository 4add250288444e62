"""A run as ROS 2 topics: message building, the MCAP recording, the Foxglove live view and the video."""
