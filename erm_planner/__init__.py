"""erm_planner: robust contact-implicit trajectory optimization over uncertain terrain.

The Expected Residual Minimization (ERM) method of Drnach & Zhao, RA-L 2021, as a
ROS-free library (models, transcription, contact handling, solver, simulator) with
thin ROS 2 nodes on top (:mod:`erm_planner.ros`).
"""

__version__ = "0.1.0"
