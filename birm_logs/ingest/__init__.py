"""Field data into birm logs: ROS 2 bags (``ros2``, via rosbags) and CSV files (``csv_table``)
become measured-only logs of ``source = "field"`` (``field_log``), on the robot of a scenario or
of a URDF (``robot``)."""
