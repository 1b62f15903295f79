"""Episode stores, training windows and data-quality scores."""
