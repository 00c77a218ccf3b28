# A run of consecutive steps of one episode, actor -> replay (/robohorizon/episode).
# Arrays are flattened row-major; their shapes are given in the comments (T = num_steps).

std_msgs/Header header
string actor_id
uint64 episode_id
uint32 chunk_index                # 0, 1, ... within the episode
bool last_chunk                   # true on the episode's final chunk
string task
int64 seed                        # the episode's initial-state seed
string description               # the task description the episode was recorded under
string meta_json                 # Episode.meta as JSON (provenance, reward-label source, ...)
bool demo                         # true: an expert demonstration (the replay's demo pool)
uint32 num_steps                  # T
uint32 resolution                 # H = W, pixels
string[] view_names               # V names, order of the images' second axis
uint8[] images                    # (T, V, H, W, 3) rgb8
uint32 joint_dim                  # J
float32[] joint_pos               # (T, J) rad / m
float32[] joint_vel               # (T, J) rad/s / m/s
float32[] gripper_open            # (T,) 1 = open
float32[] gripper_opening_m       # (T,) metres
uint32 action_dim                 # A (4: dx, dy, dz in metres, gripper open 1/0)
float32[] actions                 # (T, A)
float32[] rewards                 # (T,)
int16[] stages                    # (T,) completed stages, -1 unknown
bool[] success                    # (T,)
string[] state_names              # S names
float32[] state_values            # (T, S)
