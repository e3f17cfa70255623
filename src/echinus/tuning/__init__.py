"""Where tuning goes (docs/learning.md): ``echinus train``, evolution strategies over the learned policy
(echinus.control.policy) on batched closed-loop trials of the compiled loop. Above echinus.eval, whose
trials, scoring and statistics it uses."""
