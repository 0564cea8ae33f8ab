"""The services, one folder per process."""
