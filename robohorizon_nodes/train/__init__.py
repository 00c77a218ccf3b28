"""The one-process trainer (issue 10, item 5): env -> encoder -> Policy -> replay -> Learner, evaluation, the
BC-alone baseline's loop. ROS-free; the next issue's graph is measured against this loop."""
