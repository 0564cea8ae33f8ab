"""The benchmark: episodes, the speaker that writes their instructions, and the splits."""
