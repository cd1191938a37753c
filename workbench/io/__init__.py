"""Files in and out: loading user files, output folders that never destroy a user's files, portable paths."""
