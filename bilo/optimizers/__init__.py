"""Optimizers behind one breath-level ask/tell interface (`base.Optimizer`)."""
