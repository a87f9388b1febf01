"""Models: the robot (``Robot``, ``load_robot``) and the carried objects (``Cup``)."""
