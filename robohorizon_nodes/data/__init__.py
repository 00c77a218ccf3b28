"""Episodes, the on-disk episode store, the replay, and MCAP recording; no ROS imports.

Map of the package:
    action_space.py    the 4-d end-effector action: sim units <-> policy units [-1, 1]^4, the sim range check
    episode.py         Episode: per-step arrays of the four views, proprioception, actions, task state, rewards
    atomic.py          durable file replacement (temporary name, fsync, rename, fsync the folder)
    episode_store.py   the on-disk episode store: one directory, readable with numpy alone
    episode_recorder.py  an episode from lock-step observations, rewards attached by step id; cut into chunks
    codec.py           the wire layout of observations, actions and episode chunks, written once, without ROS
    ros2_schema.py     ``ros2msg`` schema text for MCAP from the ``.msg`` files
    mcap_io.py         MCAP recording of episodes on the graph's topics;  mcap_recorder.py: already-serialised
                       (CDR) messages to MCAP, as rosbag2 does
    augment.py         front-view augmentation for cached features (random shift, brightness/contrast jitter)
    rate_limiter.py    samples-per-insert limiter (Reverb's SampleToInsertRatio), never blocking
    replay_config.py   the ``replay`` config section: capacity, sequence length, demo ratio, augmentation
    replay_storage.py  the replay's on-disk format: append-only chunk files + a manifest replaced by rename
    replay.py          Replay: demo and online pools with cached encoder features, sampled as fixed-length sequences
    replay_chunks.py   chunked, idempotent inserts keyed (actor_id, episode_id, chunk_index); stale chunks dropped

Imports run one way: episode <- episode_recorder; episode <- codec <- mcap_io; atomic, episode <- episode_store;
atomic <- replay_storage <- replay <- replay_chunks (replay also takes replay_config, augment and action_space;
codec takes action_space).
"""
