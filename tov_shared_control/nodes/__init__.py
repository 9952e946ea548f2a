"""The ROS 2 nodes, on the core: one ``main()`` per node module; message conversions
(:mod:`.conversions`), QoS profiles (:mod:`.qos`), parameters (:mod:`.params`) and the parts
the nodes share. A node converts messages, holds parameters and runs timers; the algorithm
is in the core."""
