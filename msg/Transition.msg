# One executed step of a robot that acts for a learner in another process (node.learner:
# remote), published on /apc/transitions. The learner stores each (robot_id, seq) once.

std_msgs/Header header     # the stamp of the observation the action answered
string robot_id            # node.remote.robot_id
string learner_id          # the learner it is for (node.remote.learner_id); others ignore it
uint64 seq                 # per robot, one more each step; a step sent again keeps its number
uint64 first_seq           # this run's first number, the robot's start time in microseconds:
                           # a restarted robot numbers on past its last run
uint64 oldest_seq          # the oldest step the robot still holds: none before it will come
string spec_hash           # the agent spec's hash; the learner refuses another spec's steps
float32[] obs
float32[] action           # the executed action
float32 reward
float32[] next_obs
bool terminated            # a terminal state: no bootstrapping
bool truncated             # cut by a time limit
uint32 chosen              # the actor that chose the action
float32[] latent           # that actor's latent
bool blended               # apc.compose: blend (no actor's latent is the action's)
float64[] probabilities    # the arbitrator's, per actor
float64[] q_values         # min(Q1, Q2) of every actor's latent
bool warmup                # a warm-up step
bool action_clamped        # the flow's action was clamped to the action bound
