"""ROS-free pieces of the actor/learner graph (issue 11): retry backoff, the actor's chunk spool, durable
counters, policy-weight checks, episode recording from lock-step messages, the learner's update schedule."""
