# The outcome of one environment step, published by the robot side (the simulator bridge) on
# /apc/step together with the observation it produced. The header stamp equals the stamp of that
# observation, so a node can join the two. step = 0 marks the first observation of an episode
# (reward 0, nothing to learn from); step = k > 0 reports the k-th step of the episode.

std_msgs/Header header
float64 reward
bool terminated       # the episode ended in a terminal state: do not bootstrap
bool truncated        # the episode was cut off (time limit): bootstrap from the next observation
bool success          # the task's success condition held after this step
uint32 episode        # episode index since the simulator started, from 0
uint32 step           # step index within the episode (0 = reset observation)
