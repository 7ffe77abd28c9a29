"""Small example programs, allow-listed for recording and replay."""
