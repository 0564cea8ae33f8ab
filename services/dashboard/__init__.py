"""The dashboard service: a web page on localhost that watches the bus (episodes, panoramas, health)."""
