"""Command-line tools of the ROS side: the ``erm-plan request`` / ``replay-mcap`` /
``demo`` / ``launch`` sub-commands (:mod:`.commands`), starting and stopping the nodes as
processes (:mod:`.launch`) and the client of a running planner and simulator
(:mod:`.client`)."""
