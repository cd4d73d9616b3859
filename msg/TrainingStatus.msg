# The node's learning and safety counters, published on /apc/status once a second.

std_msgs/Header header
uint64 steps               # environment steps taken (transitions observed)
uint64 episodes            # episodes finished
string[] actor_names
uint64[] updates           # gradient updates per actor so far
float64[] critic_loss      # latest critic loss per actor (NaN before the first update)
float64[] actor_loss       # latest actor loss per actor (NaN before the first update)
float64[] alpha            # entropy temperature per actor
float64[] latents_out_of_bound # per actor: share of its reward-shared latents T~(a; s) outside the latent bound
float64 updates_per_step   # achieved updates per actor per environment step
float64 success_rate       # over the last 20 episodes
float64 episode_return     # of the last finished episode
uint64 rejected_inputs     # messages rejected (non-finite, wrong length, unknown / missing joint)
uint64 zero_commands       # zero commands published by the watchdog or after a rejection
uint64 stale_inputs        # times the newest observation was older than the watchdog timeout
uint64 limited_commands    # commands cut to node.command limits (planar speed / acceleration, joint position / velocity / acceleration)
string learner_link        # node.learner: remote: up, waiting or lost ("" with a local learner)
uint64 snapshot_version    # remote: the learner's update rounds in the snapshot acted with (0 before the first)
float64 snapshot_age_s     # remote: seconds since that snapshot came (NaN before the first)
