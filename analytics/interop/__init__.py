"""Real robots' recordings in and out: ROS 2 bags imported as grasplog sessions, and
sessions exported as ROS 2 bags and LeRobot datasets."""
