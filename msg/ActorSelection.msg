# One decision of the APC selector, published by the node on /apc/selection for every command.
# The header stamp is the stamp of the observation the decision answers.

std_msgs/Header header
uint32 chosen             # index into actor_names of the actor whose action was executed
string[] actor_names      # actor 0 is the prior-free actor; then one per prior
float64[] probabilities   # softmax(Q / eta) over the actors
float64[] q_values        # min(Q1, Q2)(s, z_l) of each actor's sampled latent
bool warmup               # true while learning_starts has not been reached (random actor)
bool action_clamped       # the chosen action was clamped to the action bounds
