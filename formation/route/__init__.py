"""Routes: a leader trajectory through waypoints given in the config or in a planner's mission
file (QGroundControl .plan, QGC WPL 110 .waypoints), with smooth corners and the checks that the
fleet can fly it. Pure (reads the mission file it is given, nothing else)."""
