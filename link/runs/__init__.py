"""A run from request to folder: direct (A1) and networked, the finish, crash recovery."""
