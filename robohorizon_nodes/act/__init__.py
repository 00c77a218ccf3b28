"""Act (paper §3.5): actor-critic with key-horizon imagination and BC, the learner and the policy; no ROS imports.

Map of the package:
    config.py            AgentConfig, the ``agent`` config section: plan/'s WorldModelConfig + actor-critic, learner
    truncated_normal.py  the actor's truncated normal on [low, high], reparameterised
    behavior.py          the behaviour: actor, critic with a slow target, imagination over key-horizons,
                         lambda-returns, the auxiliary BC loss
    learner.py           Learner: one update = a world-model step, then actor and critic steps on imagination;
                         exports the policy's weights, checkpoints
    policy.py            Policy: front-view features -> action in sim units, recurrent state kept between calls
    lr_schedule.py       the one-cycle learning-rate shape (the BC baseline's; the actor's with actor_cycle_updates)
    bc_agent.py          the BC-alone baseline (BCLearner, BCPolicy) on the same frozen features
    control_step.py      one control step (front image -> features -> action, proprioception when the policy reads
                         it), shared by the one-process Collector and actor_node
    actor_cycle.py       the one actor loop: reset, act on each observation, rewards by step id, resend/abandon,
                         finish, ship; actor_node drives it over ROS, the Collector over an in-process env

Imports run one way: config, truncated_normal <- behavior <- learner, policy; control_step <- actor_cycle (the
world model comes from plan/, the frozen features from sense/, the action space's sim <-> policy units from
data/action_space.py, the episode being recorded from data/episode_recorder.py).
"""
