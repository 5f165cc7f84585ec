"""The simulated world: PyBullet only, no RL words.

:class:`World` owns one PyBullet client with the road, the E-puck and the other robots;
``step(motor_action)`` advances one control period and ``sense()`` returns what the robot's
camera regions and IR sensors read, beside a ground-truth record.
"""
