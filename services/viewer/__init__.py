"""The web view: a page that draws the robot, its sensors and its decisions live."""
