"""Output files that never destroy data: checks before any work, atomic writes, clean-up."""
