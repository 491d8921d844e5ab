"""The engines that simulate a task over the learned model (the reference interpreter, the
vectorized engines, the exact evaluator, the continuation from a state) behind one interface and
a registry, and the monitor."""
