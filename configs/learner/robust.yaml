# The robust learning law: the paper's law (default.yaml) plus a zero-phase
# low-pass Q-filter on the learned TP between epochs (cmpx/qfilter.py), so that
# |F (1 + PC)/(1 + PC + PKQ)| < 1 over the band (docs/learner.md, docs/stability.md).
defaults:
  - default
  - _self_

# Designed, not tuned: the highest cutoff at which the configured ratio stays
# <= 0.9 over the band, from the P and Q identified at the defaults
# (cmpx/stability/design.py; `cmpx stability learner=robust` prints it:
# 14.605 rad/s for order 2), rounded down to 0.1 rad/s.
q_filter_cutoff: 14.6  # rad/s (2.32 Hz), of one pass
q_filter_order: 2

# The feedback error also carries the orientation error (docs/learner.md, "The
# orientation channel"). A stated rule, not tuned: the same gains relative to
# the controller in both channels, alpha_r / kp_rot = alpha_t / kp_pos and
# beta_r / kp_rot = beta_t / kp_pos, with the compliant controller's
# kp_rot / kp_pos = 30 / 500 (configs/controller/compliant.yaml):
# 20 x 0.06 = 1.2 for both.
alpha_r: 1.2           # Nm/rad
beta_r: 1.2            # Nm s/rad
