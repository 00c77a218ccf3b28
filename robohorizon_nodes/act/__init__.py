"""Act (paper §3.5): actor-critic with key-horizon imagination and BC, the learner and the policy."""
