"""The planning service without ROS: what the planner node does between its channels.

* :mod:`.broker`: the request queue (bounded, BUSY when full), exactly-once answers,
  DUPLICATE_REQUEST for an id already queued or being solved, cancel (queued and
  running), the hand-off to the solver worker.
* :mod:`.solver_worker`: where the solves run (a worker process with crash isolation
  and a hard stop, or a thread), each running a job function (the planner's solve
  unless a caller, e.g. a test, gives another).

Nothing here imports rclpy: the planner node (:mod:`erm_planner.ros.planner_node`)
wires its topic, service and action to a :class:`~.broker.RequestBroker` and turns
its :class:`~.broker.Answer` objects into messages.
"""
