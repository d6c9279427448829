"""Learning orders: training from demo files or the store, feedback refits, ordering parts."""
