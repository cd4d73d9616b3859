# A learner's heartbeat, published on /apc/learner every node.remote.status_period_ms: robots
# judge the link by it, send again what it has not received, and drop what its newest
# checkpoint holds.

std_msgs/Header header
string learner_id          # node.remote.learner_id
string spec_hash           # the agent spec's hash
uint64 version             # the newest snapshot's version (0 before the first)
uint64 steps               # transitions stored, every robot's
string[] robot_ids         # every robot heard from
uint64[] stored_seq        # per robot: the highest seq stored
uint64[] saved_seq         # per robot: the highest seq in the newest checkpoint
uint64[] taken_seq         # per robot: the highest seq taken off the wire, waiting to be stored
                           # (stored_seq when a gap waits for lost steps): a robot sends again
                           # only what comes after it
