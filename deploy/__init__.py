"""Deployment stack: hardware adapters, FCD serial driver, safety supervisor, run loop."""
