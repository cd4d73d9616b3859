# One chunk of a learner's policy snapshot, published on /apc/snapshot: every actor's latent
# policy and twin critics (the flows do not change while learning: each robot loads its own).
# A robot acts on a snapshot once every chunk of one version has come.

std_msgs/Header header     # when the snapshot was taken
string learner_id          # node.remote.learner_id of the learner that sent it
string spec_hash           # the agent spec's hash; a robot refuses another spec's snapshot
uint64 version             # the learner's update rounds when it was taken
bool learning              # the warm-up is over
uint32 chunk               # 0, 1, ... chunks - 1
uint32 chunks
uint32 values              # weights in the whole snapshot
string encoding            # f32 or bf16, little-endian
uint8[] data               # this chunk's bytes of the weights
