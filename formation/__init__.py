"""formation."""
