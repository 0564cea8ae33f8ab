"""The judge service: look backward (audit the trajectory, choose a meta-skill)."""
